//! The segment polynomial every MDLg joint evaluates: an inherited start
//! state plus Hermite end-point terms plus "bubble" terms, on normalised time
//! τ ∈ [0, 1].
//!
//! For continuity order `r` (0: C0, 1: C1, 2: C2) a segment of duration `T`
//! starting in state `(p₀, v₀, a₀)` is
//!
//! ```text
//! Q(τ) = p₀ + V₀ τ + A₀ τ²/2 + Σᵢ cᵢ bᵢ(τ),   V₀ = v₀T, A₀ = a₀T²
//! ```
//!
//! The first three terms extrapolate the previous segment's end state (the
//! first segment starts at rest). Derivatives up to `r` are thereby
//! continuous; derivatives above `r` are only *predicted*, which makes the
//! coefficients small when the motion continues smoothly.
//!
//! where the basis `bᵢ` is, in this order:
//! - `r + 1` end-point terms `Hₑ` (e = 0 … r): the Hermite functions of degree
//!   `2r + 1` whose derivatives 0…r vanish at τ = 0 and at τ = 1 except the
//!   e-th derivative at τ = 1, which is 1; scaled so that max|Hₑ| = 1 on [0, 1]
//!   (H₀ already has max 1). So `c₀` is the end position's deviation from the
//!   extrapolation, `c₁` (scaled) the end velocity's, and so on;
//! - bubbles `Bₘ(τ) = 4^{r+1} (τ(1−τ))^{r+1} Pₘ(2τ − 1)` (Pₘ Legendre,
//!   m = 0, 1, …), which leave both end states untouched, max|Bₘ| ≤ 1.
//!
//! A segment may carry a time warp `a` ∈ [−1, 1] ([`warp`]): `Q` is then
//! evaluated at `u = τ + a·τ(1 − τ)`, with the inherited terms rescaled so
//! that the start state is still the previous segment's end state. A joint
//! that follows a smooth path under an accelerating (a < 0) or braking
//! (a > 0) time law is a low-degree polynomial in `u`.
//!
//! Or it may run on a trapezoidal time law ([`Law`]) shared by every joint
//! of a row: the polynomial is then evaluated at the law's `u(τ)` and
//! inherits the start position and (under C1) velocity.
//!
//! Derivatives 0…r of consecutive segments therefore agree at the joint by
//! construction: the next segment inherits the end state the joint computes.
//! What a joint computes is [`crate::poly32`]'s single-precision evaluation
//! ([`Segment::eval`], [`Segment::pos_tau`], [`Segment::end_state`]); this
//! module's f64 basis serves the encoder's least squares
//! ([`Segment::eval_tau_f64`] is the exact polynomial). Position continuity
//! is exact in floating point (every term but the inherited ones and H₀ is
//! exactly 0 at τ = 1, and H₀(1) = 1 exactly, in f32 too).

use crate::poly32::Prepared;

/// Most coefficients in one segment: `r + 1 ≤ 3` end-point terms plus
/// [`MAX_BUBBLES`] bubbles.
pub const MAX_COEFS: usize = 3 + MAX_BUBBLES;
/// Most bubble terms in one segment.
pub const MAX_BUBBLES: usize = 20;

/// Continuity order at segment joins.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Continuity {
    /// Position continuous.
    C0 = 0,
    /// Position and velocity continuous (the default).
    #[default]
    C1 = 1,
    /// Position, velocity and acceleration continuous.
    C2 = 2,
}

impl Continuity {
    /// `r`: the highest continuous derivative.
    pub fn order(self) -> usize {
        self as usize
    }

    /// From `r` (0, 1, 2).
    pub fn from_order(r: u8) -> Option<Self> {
        match r {
            0 => Some(Self::C0),
            1 => Some(Self::C1),
            2 => Some(Self::C2),
            _ => None,
        }
    }
}

/// Position \[rad\], velocity [rad/s] and acceleration [rad/s²] at an instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct State {
    /// Position \[rad\].
    pub p: f64,
    /// Velocity [rad/s].
    pub v: f64,
    /// Acceleration [rad/s²].
    pub a: f64,
}

/// Value and first two τ-derivatives.
type D3 = (f64, f64, f64);

/// End-point term `e` for continuity `r`, scaled (value, d/dτ, d²/dτ²).
#[inline]
pub(crate) fn endpoint(r: usize, e: usize, t: f64) -> D3 {
    let (t2, t3) = (t * t, t * t * t);
    match (r, e) {
        (0, _) => (t, 1.0, 0.0),
        (1, 0) => (3.0 * t2 - 2.0 * t3, 6.0 * t - 6.0 * t2, 6.0 - 12.0 * t),
        (1, _) => {
            let s = 27.0 / 4.0;
            (s * (t3 - t2), s * (3.0 * t2 - 2.0 * t), s * (6.0 * t - 2.0))
        }
        (_, 0) => {
            let (t4, t5) = (t2 * t2, t2 * t3);
            (
                10.0 * t3 - 15.0 * t4 + 6.0 * t5,
                30.0 * t2 - 60.0 * t3 + 30.0 * t4,
                60.0 * t - 180.0 * t2 + 120.0 * t3,
            )
        }
        (_, 1) => {
            let (t4, t5) = (t2 * t2, t2 * t3);
            let s = 81.0 / 16.0;
            (
                s * (-4.0 * t3 + 7.0 * t4 - 3.0 * t5),
                s * (-12.0 * t2 + 28.0 * t3 - 15.0 * t4),
                s * (-24.0 * t + 84.0 * t2 - 60.0 * t3),
            )
        }
        (_, _) => {
            let (t4, t5) = (t2 * t2, t2 * t3);
            let s = 0.5 / 0.01728;
            (
                s * (t3 - 2.0 * t4 + t5),
                s * (3.0 * t2 - 8.0 * t3 + 5.0 * t4),
                s * (6.0 * t - 24.0 * t2 + 20.0 * t3),
            )
        }
    }
}

/// Evaluates basis function `i` (end-point terms first, then bubbles) for
/// continuity `r` at τ: (value, d/dτ, d²/dτ²).
#[inline]
pub fn basis(r: usize, i: usize, tau: f64) -> (f64, f64, f64) {
    if i <= r {
        return endpoint(r, i, tau);
    }
    let m = i - r - 1;
    // Legendre Pₘ(x), x = 2τ − 1, with d/dx and d²/dx².
    let x = 2.0 * tau - 1.0;
    let (mut p0, mut d0, mut s0) = (1.0, 0.0, 0.0);
    let (mut p1, mut d1, mut s1) = (x, 1.0, 0.0);
    if m == 0 {
        p1 = p0;
        d1 = d0;
        s1 = s0;
    } else {
        for n in 1..m {
            let nf = n as f64;
            let p2 = ((2.0 * nf + 1.0) * x * p1 - nf * p0) / (nf + 1.0);
            let d2 = d0 + (2.0 * nf + 1.0) * p1;
            let s2 = s0 + (2.0 * nf + 1.0) * d1;
            (p0, d0, s0, p1, d1, s1) = (p1, d1, s1, p2, d2, s2);
        }
    }
    // To τ: d/dτ = 2 d/dx.
    let (lp, ld, ls) = (p1, 2.0 * d1, 4.0 * s1);
    let (w, dw, ddw) = bubble_weight(r, tau);
    (w * lp, dw * lp + w * ld, ddw * lp + 2.0 * dw * ld + w * ls)
}

/// Legendre recurrence factors `(2n+1)/(n+1)` and `n/(n+1)` for n = 1 … .
pub(crate) const LEGENDRE_AB: [(f64, f64); MAX_BUBBLES] = {
    let mut t = [(0.0, 0.0); MAX_BUBBLES];
    let mut n = 1;
    while n < MAX_BUBBLES {
        let nf = n as f64;
        t[n] = ((2.0 * nf + 1.0) / (nf + 1.0), nf / (nf + 1.0));
        n += 1;
    }
    t
};

/// Values of basis functions `0..out.len()` at τ, in one pass, for the
/// encoder's least-squares fits: `basis(r, i, tau).0` to within a few ulp
/// (the recurrence multiplies by precomputed factors instead of dividing),
/// in O(n) instead of O(n²). What the joint plays is checked separately with
/// [`Segment::pos_tau`], the joint's own arithmetic.
pub fn basis_values(r: usize, tau: f64, out: &mut [f64]) {
    let mut st = [0.0; 4];
    basis_values_from(r, tau, out, 0, &mut st);
}

/// [`basis_values`] in steps: writes the values `from..out.len()`, where
/// `st` is what the call that wrote `..from` left (anything when `from` is
/// 0). `from` is 0 or at least `r + 1`. The values are those of one
/// [`basis_values`] call, bit for bit (the same operations in the same
/// order), so a fit can add terms without recomputing the first ones.
pub fn basis_values_from(r: usize, tau: f64, out: &mut [f64], from: usize, st: &mut [f64; 4]) {
    let n = out.len();
    // st = [w, x, p0, p1]: the bubbles' weight, 2τ − 1, and the last two
    // Legendre values of the recurrence.
    if from == 0 {
        for (e, v) in out.iter_mut().enumerate().take((r + 1).min(n)) {
            *v = endpoint(r, e, tau).0;
        }
        if n <= r + 1 {
            return;
        }
        let x = 2.0 * tau - 1.0;
        *st = [bubble_weight(r, tau).0, x, 1.0, x];
    }
    let [w, x, mut p0, mut p1] = *st;
    let mut k = from.max(r + 1);
    // The first two bubbles, then the recurrence.
    while k < n && k < r + 3 {
        out[k] = w * if k == r + 1 { 1.0 } else { x };
        k += 1;
    }
    let ab = &LEGENDRE_AB[..];
    while k < n {
        let (a, b) = ab[k - r - 2];
        let p2 = a * x * p1 - b * p0;
        (p0, p1) = (p1, p2);
        out[k] = w * p2;
        k += 1;
    }
    *st = [w, x, p0, p1];
}

/// The bubbles' weight `w = 4^{r+1} u^{r+1}`, `u = τ − τ²`, with its first
/// two τ-derivatives.
#[inline]
pub(crate) fn bubble_weight(r: usize, tau: f64) -> (f64, f64, f64) {
    let u = tau - tau * tau;
    let (du, ddu) = (1.0 - 2.0 * tau, -2.0);
    let k = (r + 1) as u32;
    let scale = crate::math::powi(4.0, k);
    let w = scale * crate::math::powi(u, k);
    let dw = scale * f64::from(k) * crate::math::powi(u, k - 1) * du;
    let ddw = scale
        * f64::from(k)
        * (if k >= 2 {
            f64::from(k - 1) * crate::math::powi(u, k - 2) * du * du
        } else {
            0.0
        } + crate::math::powi(u, k - 1) * ddu);
    (w, dw, ddw)
}

/// One joint's segment as the joint plays it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Start time \[s\].
    pub t0: f64,
    /// Duration `T` \[s\], > 0.
    pub dur: f64,
    /// Start state (inherited from the previous segment's end).
    pub start: State,
    /// Continuity order.
    pub cont: Continuity,
    /// Number of coefficients in use (0 ..= MAX_COEFS).
    pub n: usize,
    /// Coefficients in radians (the basis is dimensionless).
    pub c: [f64; MAX_COEFS],
    /// Time warp `a`, −1 ..= 1 (0: none): the polynomial is evaluated at
    /// `u = τ + a·τ(1 − τ)` instead of τ (see [`warp`]).
    pub warp: f64,
    /// A trapezoidal time law ([`Law`]) the polynomial runs on instead (then
    /// `warp` is 0).
    pub law: Option<Law>,
    /// A jerk profile instead of the polynomial: then `n`, `c`, `warp` and
    /// `law` are unused (0, zero, 0, `None`).
    pub profile: Option<JerkProfile>,
}

/// Most phases of a [`JerkProfile`].
pub const MAX_PHASES: usize = 12;
/// Phase boundaries of a [`JerkProfile`] are in 1/`PHASE_UNIT` of a tick
/// (a block codes its lengths in multiples of 2⁰ … 2⁷ of that unit:
/// [`crate::stream::ProfileBlock::res`]).
pub const PHASE_UNIT: u32 = 8192;

/// A segment made of phases of constant jerk: `+J`, `0` or `−J`, each
/// starting at a multiple of 1/[`PHASE_UNIT`] tick, from the inherited
/// position, velocity and acceleration. It is what a jerk-limited planner
/// (Ruckig, a drive's S-curve generator) emits: each joint exactly
/// piecewise cubic with one jerk magnitude, its switches between samples.
/// A polynomial on the tick grid can follow such a switch only with many
/// terms; a profile places it to a thousandth of a tick with a handful of
/// bits. Evaluated as [`crate::poly32`] defines (f64 phase states once,
/// f32 per instant).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JerkProfile {
    /// Jerk magnitude `J` \[rad per tick³\], finite and > 0.
    pub jerk: f32,
    /// Phases in use, 1 ..= [`MAX_PHASES`].
    pub n: u8,
    /// Each phase's jerk: −1, 0 or +1 times `J`.
    pub dir: [i8; MAX_PHASES],
    /// Each phase's start from the segment's start, in 1/[`PHASE_UNIT`]
    /// tick: `start[0] = 0`, increasing, every start below
    /// `ticks · PHASE_UNIT`; the last phase runs to the segment's end.
    pub start: [u32; MAX_PHASES],
    /// The segment's length \[ticks\] (its duration is `ticks` ticks),
    /// below [`MAX_PROFILE_TICKS`].
    pub ticks: u32,
}

/// A [`JerkProfile`] spans fewer ticks than this (its phase starts in
/// 1/[`PHASE_UNIT`] tick fit a `u32`).
pub const MAX_PROFILE_TICKS: u32 = 1 << 19;

impl JerkProfile {
    /// Each phase's start state relative to the segment's start position,
    /// in ticks: deviation \[rad\], velocity \[rad/tick\], acceleration
    /// \[rad/tick²\], from the inherited velocity `v0` and acceleration `a0`
    /// in the same units; in f64, phase by phase (what a joint computes once
    /// per segment, [`crate::poly32`]).
    pub fn phase_states(&self, v0: f64, a0: f64) -> [(f64, f64, f64); MAX_PHASES] {
        let mut out = [(0.0, 0.0, 0.0); MAX_PHASES];
        let (mut d, mut v, mut a) = (0.0, v0, a0);
        let n = usize::from(self.n).min(MAX_PHASES);
        for k in 0..n {
            out[k] = (d, v, a);
            if k + 1 < n {
                let l = f64::from(self.start[k + 1] - self.start[k]) / f64::from(PHASE_UNIT);
                let j = f64::from(self.dir[k]) * f64::from(self.jerk);
                d += l * (v + l * (0.5 * a + l * (j / 6.0)));
                v += l * (a + 0.5 * l * j);
                a += l * j;
            }
        }
        out
    }

    /// The phase at `x` ticks from the segment's start (the first for
    /// `x` < 0) and `x` from that phase's start, in f32 as a joint computes
    /// it.
    #[inline]
    pub fn phase_at(&self, x: f32) -> (usize, f32) {
        let n = usize::from(self.n).clamp(1, MAX_PHASES);
        let mut k = 0;
        while k + 1 < n && self.start[k + 1] as f32 / PHASE_UNIT as f32 <= x {
            k += 1;
        }
        (k, x - self.start[k] as f32 / PHASE_UNIT as f32)
    }

    /// Whether the fields satisfy their stated ranges.
    pub fn is_valid(&self) -> bool {
        let n = usize::from(self.n);
        (1..=MAX_PHASES).contains(&n)
            && self.jerk.is_finite()
            && self.jerk > 0.0
            && self.ticks > 0
            && self.ticks < MAX_PROFILE_TICKS
            && self.start[0] == 0
            && self.start[..n].windows(2).all(|w| w[0] < w[1])
            && u64::from(self.start[n - 1]) < u64::from(self.ticks) * u64::from(PHASE_UNIT)
            && self.dir[..n].iter().all(|d| (-1..=1).contains(d))
    }
}

/// Units of a [`Law`]'s knots: fractions of the segment in 1/4096.
pub const LAW_KNOT_UNIT: u16 = 4096;
/// Units of a [`Law`]'s end speeds: fractions of the cruise speed in
/// 1/16384. 1/1024 was too coarse at 1e-5 rad: a speed off by half a unit
/// moves u along the whole ramp, with a kink at the knot that no
/// polynomial absorbs (a 6-joint 4 s move at 1 ms took no law at 1e-5;
/// with 1/16384 its stream went from 2889 to 1691 wire bits).
pub const LAW_SPEED_UNIT: u16 = 16384;

/// A trapezoidal time law on one segment: `u(τ)` with a piecewise-linear
/// speed du/dτ that rises linearly from `s0` (relative to the cruise speed)
/// at τ = 0 to 1 at τ = `ta`, stays there until `td`, and falls linearly to
/// `s1` at τ = 1; scaled so that u(0) = 0 and u(1) = 1 exactly.
///
/// It is what a planner's constant-acceleration / cruise / constant-braking
/// move looks like in time, shared by every joint on the path: each joint is
/// then a smooth function of the path parameter alone, a low-degree
/// polynomial in `u` over the whole move, where a polynomial in τ would
/// need a segment per phase. A [`warp`] is the one-phase special case. The
/// law is C1 (its speed is continuous; its acceleration jumps at `ta` and
/// `td`, as the planner's does), so streams use it only under C0 or C1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Law {
    /// End of the speed ramp-up, in 1/[`LAW_KNOT_UNIT`] of the segment.
    pub ta: u16,
    /// Length of the ramp-down (1 − start of braking), in 1/[`LAW_KNOT_UNIT`];
    /// `ta + te ≤ LAW_KNOT_UNIT`.
    pub te: u16,
    /// Start speed in 1/[`LAW_SPEED_UNIT`] of the cruise speed, ≤ 16384;
    /// 0 when `ta` is 0 (no ramp-up: the segment starts at cruise speed).
    pub s0: u16,
    /// End speed, like `s0`; 0 when `te` is 0.
    pub s1: u16,
}

impl Law {
    /// Whether the fields are in range (and canonical).
    pub fn is_valid(&self) -> bool {
        // Each knot fits its 12-bit field: a law braking over the whole
        // segment has `te` = 4095, not 4096 (which the field cannot hold:
        // a stream with it did not decode).
        self.ta < LAW_KNOT_UNIT
            && self.te < LAW_KNOT_UNIT
            && u32::from(self.ta) + u32::from(self.te) <= u32::from(LAW_KNOT_UNIT)
            && self.s0 <= LAW_SPEED_UNIT
            && self.s1 <= LAW_SPEED_UNIT
            && (self.ta > 0 || self.s0 == 0)
            && (self.te > 0 || self.s1 == 0)
    }

    /// `(ta, td, s0, s1, A)` as reals: knots, end speeds and the area under
    /// the unscaled speed.
    #[inline]
    fn reals(&self) -> (f64, f64, f64, f64, f64) {
        let k = f64::from(LAW_KNOT_UNIT);
        let v = f64::from(LAW_SPEED_UNIT);
        let ta = f64::from(self.ta) / k;
        let td = 1.0 - f64::from(self.te) / k;
        let s0 = if self.ta > 0 {
            f64::from(self.s0) / v
        } else {
            1.0
        };
        let s1 = if self.te > 0 {
            f64::from(self.s1) / v
        } else {
            1.0
        };
        let area = 0.5 * ta * (1.0 + s0) + (td - ta) + 0.5 * (1.0 - td) * (1.0 + s1);
        (ta, td, s0, s1, area)
    }

    /// `(u, du/dτ, d²u/dτ²)` at τ (not clamped: beyond the segment the end
    /// phases continue).
    #[inline]
    pub fn at(&self, tau: f64) -> (f64, f64, f64) {
        let (ta, td, s0, s1, area) = self.reals();
        if self.ta > 0 && tau < ta {
            let g = (1.0 - s0) / ta;
            let f = s0 + g * tau;
            let big_f = s0 * tau + 0.5 * g * tau * tau;
            (big_f / area, f / area, g / area)
        } else if self.te > 0 && tau > td {
            // From the end, so that u(1) = 1 exactly.
            let w = 1.0 - tau;
            let g = (1.0 - s1) / (1.0 - td);
            let f = s1 + g * w;
            let big_g = s1 * w + 0.5 * g * w * w;
            (1.0 - big_g / area, f / area, -g / area)
        } else {
            let big_f = 0.5 * ta * (1.0 + s0) + (tau - ta);
            (big_f / area, 1.0 / area, 0.0)
        }
    }

    /// Start terms in `u` from the start velocity per τ (`v0 = v·T`) for
    /// continuity order `r`: under C1 the segment starts with the inherited
    /// velocity (`V₀ = v0/u'(0)`); nothing else is inherited (a law is
    /// used under C0 and C1 only, and an inherited acceleration, divided by
    /// u'(0)², would swamp a slowly starting law). A law that starts at
    /// rest (s0 = 0) starts at rest whatever it inherits; the encoder uses
    /// such a law only from rest.
    #[inline]
    fn start_terms(&self, r: usize, v0: f64) -> (f64, f64) {
        let du = self.at(0.0).1;
        if r == 0 || du <= 0.0 {
            return (0.0, 0.0);
        }
        (v0 / du, 0.0)
    }
}

/// The warped time `u(τ) = τ + a·τ(1 − τ)` with du/dτ and d²u/dτ², and the
/// inherited start terms `(V₀, A₀)` in `u` that give the segment the start
/// velocity `v0·T` and acceleration `a0·T²` per τ (arguments already in τ
/// units).
///
/// A warp stretches a segment's start and compresses its end (a < 0) or
/// the reverse (a > 0) while both ends stay put: a planner's accelerating
/// or braking phase, whose joints follow a smooth path under a quadratic
/// time law, becomes a low-degree polynomial in `u`. With a = 0, u = τ.
#[inline]
pub fn warp(a: f64, tau: f64) -> (f64, f64, f64) {
    (
        tau + a * tau * (1.0 - tau),
        1.0 + a - 2.0 * a * tau,
        -2.0 * a,
    )
}

/// Start terms in `u` for warp `a` from the start terms per τ. With
/// a = −1 (du/dτ = 0 at the start: a segment that leaves rest) the
/// segment starts at rest in `u` whatever it inherits; the encoder uses
/// that warp only from rest.
#[inline]
fn warped_start(a: f64, v0: f64, a0: f64) -> (f64, f64) {
    let d = 1.0 + a;
    if d <= 0.0 {
        return (0.0, 0.0);
    }
    let vu = v0 / d;
    (vu, (a0 + 2.0 * a * vu) / (d * d))
}

impl Segment {
    /// A segment that extrapolates `start` (position, velocity, acceleration) for `dur`.
    pub fn hold(t0: f64, dur: f64, start: State, cont: Continuity) -> Self {
        Self {
            t0,
            dur,
            start,
            cont,
            n: 0,
            c: [0.0; MAX_COEFS],
            warp: 0.0,
            law: None,
            profile: None,
        }
    }

    /// (Q, dQ/dτ, d²Q/dτ²) at normalised time τ (not clamped), as a joint
    /// computes them: the single-precision evaluation of
    /// [`crate::poly32`] (at τ rounded to f32; a joint's own τ comes from
    /// [`crate::poly32::tau_clamped`], see [`Self::eval`]).
    #[inline]
    pub fn eval_tau(&self, tau: f64) -> (f64, f64, f64) {
        let p = Prepared::new(self);
        let (q, dq, ddq) = p.deviation(tau as f32);
        (
            p.start_position() + f64::from(q),
            f64::from(dq),
            f64::from(ddq),
        )
    }

    /// Position only at normalised time τ, as a joint computes it: the
    /// position of [`eval_tau`] bit for bit, which is what the encoder
    /// checks every sample with.
    ///
    /// [`eval_tau`]: Self::eval_tau
    #[inline]
    pub fn pos_tau(&self, tau: f64) -> f64 {
        Prepared::new(self).pos(tau as f32)
    }

    /// (Q, dQ/dτ, d²Q/dτ²) of the segment's polynomial in f64 at τ: the
    /// function the encoder's least squares models, and the reference
    /// [`crate::poly32::Prepared::rounding_bound`] bounds the joint's
    /// evaluation against. Not what a joint plays (that is [`Self::eval_tau`]).
    pub fn eval_tau_f64(&self, tau: f64) -> (f64, f64, f64) {
        let t = self.dur;
        if let Some(pr) = &self.profile {
            // Exact phase arithmetic in ticks, then per τ.
            let n = f64::from(pr.ticks);
            let tick = t / n;
            let st = pr.phase_states(self.start.v * tick, self.start.a * tick * tick);
            let x = tau * n;
            let mut k = 0;
            while k + 1 < usize::from(pr.n)
                && f64::from(pr.start[k + 1]) / f64::from(PHASE_UNIT) <= x
            {
                k += 1;
            }
            let y = x - f64::from(pr.start[k]) / f64::from(PHASE_UNIT);
            let (d, v, a) = st[k];
            let j = f64::from(pr.dir[k]) * f64::from(pr.jerk);
            let q = d + y * (v + y * (0.5 * a + y * (j / 6.0)));
            let dq = v + y * (a + 0.5 * y * j);
            let ddq = a + y * j;
            return (self.start.p + q, dq * n, ddq * n * n);
        }
        let v0 = self.start.v * t;
        let a0 = self.start.a * t * t;
        if let Some(law) = &self.law {
            let (u, du, ddu) = law.at(tau);
            let (vu, au) = law.start_terms(self.cont.order(), v0);
            let (q, dq, ddq) = self.eval_poly(u, vu, au);
            return (q, dq * du, ddq * du * du + dq * ddu);
        }
        if self.warp == 0.0 {
            return self.eval_poly(tau, v0, a0);
        }
        let (u, du, ddu) = warp(self.warp, tau);
        let (vu, au) = warped_start(self.warp, v0, a0);
        let (q, dq, ddq) = self.eval_poly(u, vu, au);
        (q, dq * du, ddq * du * du + dq * ddu)
    }

    /// The polynomial and its first two derivatives at `tau`, with the
    /// inherited start terms `v0`, `a0` (in the units of `tau`).
    #[inline]
    fn eval_poly(&self, tau: f64, v0: f64, a0: f64) -> (f64, f64, f64) {
        let r = self.cont.order();
        let mut q = self.start.p + v0 * tau + 0.5 * a0 * tau * tau;
        let mut dq = v0 + a0 * tau;
        let mut ddq = a0;
        let n = self.n.min(MAX_COEFS);
        for i in 0..n.min(r + 1) {
            let (b, db, ddb) = endpoint(r, i, tau);
            q += self.c[i] * b;
            dq += self.c[i] * db;
            ddq += self.c[i] * ddb;
        }
        if n > r + 1 {
            // The bubbles in one pass: the weight once, the Legendre
            // recurrence advanced one degree per bubble. The arithmetic is
            // exactly that of `basis` (same operations, same order), so the
            // result is bit-identical to summing `basis(r, i, τ)`.
            let (w, dw, ddw) = bubble_weight(r, tau);
            let x = 2.0 * tau - 1.0;
            let (mut p0, mut d0, mut s0) = (1.0, 0.0, 0.0);
            let (mut p1, mut d1, mut s1) = (x, 1.0, 0.0);
            for (m, &c) in self.c[r + 1..n].iter().enumerate() {
                let (pm, dm, sm) = match m {
                    0 => (p0, d0, s0),
                    1 => (p1, d1, s1),
                    _ => {
                        let nf = (m - 1) as f64;
                        let p2 = ((2.0 * nf + 1.0) * x * p1 - nf * p0) / (nf + 1.0);
                        let d2 = d0 + (2.0 * nf + 1.0) * p1;
                        let s2 = s0 + (2.0 * nf + 1.0) * d1;
                        (p0, d0, s0, p1, d1, s1) = (p1, d1, s1, p2, d2, s2);
                        (p1, d1, s1)
                    }
                };
                let (lp, ld, ls) = (pm, 2.0 * dm, 4.0 * sm);
                q += c * (w * lp);
                dq += c * (dw * lp + w * ld);
                ddq += c * (ddw * lp + 2.0 * dw * ld + w * ls);
            }
        }
        (q, dq, ddq)
    }

    /// The position of [`Self::eval_tau_f64`], by fewer operations.
    pub fn pos_tau_f64(&self, tau: f64) -> f64 {
        if self.profile.is_some() {
            return self.eval_tau_f64(tau).0;
        }
        let t = self.dur;
        let v0 = self.start.v * t;
        let a0 = self.start.a * t * t;
        if let Some(law) = &self.law {
            let (vu, au) = law.start_terms(self.cont.order(), v0);
            return self.pos_poly(law.at(tau).0, vu, au);
        }
        if self.warp == 0.0 {
            return self.pos_poly(tau, v0, a0);
        }
        let (u, _, _) = warp(self.warp, tau);
        let (vu, au) = warped_start(self.warp, v0, a0);
        self.pos_poly(u, vu, au)
    }

    /// The position of [`Self::eval_poly`], operation for operation.
    #[inline]
    fn pos_poly(&self, tau: f64, v0: f64, a0: f64) -> f64 {
        let r = self.cont.order();
        let mut q = self.start.p + v0 * tau + 0.5 * a0 * tau * tau;
        let n = self.n.min(MAX_COEFS);
        for i in 0..n.min(r + 1) {
            q += self.c[i] * endpoint(r, i, tau).0;
        }
        if n > r + 1 {
            let w = bubble_weight(r, tau).0;
            let x = 2.0 * tau - 1.0;
            let (mut p0, mut p1) = (1.0, x);
            for (m, &c) in self.c[r + 1..n].iter().enumerate() {
                let lp = match m {
                    0 => p0,
                    1 => p1,
                    _ => {
                        let nf = (m - 1) as f64;
                        let p2 = ((2.0 * nf + 1.0) * x * p1 - nf * p0) / (nf + 1.0);
                        (p0, p1) = (p1, p2);
                        p1
                    }
                };
                q += c * (w * lp);
            }
        }
        q
    }

    /// State at time `t` \[s\], clamped to the segment, as a joint computes
    /// it ([`crate::poly32`], with the joint's τ: [`crate::poly32::tau_clamped`]).
    #[inline]
    pub fn eval(&self, t: f64) -> State {
        let p = Prepared::new(self);
        p.state(crate::poly32::tau_clamped(t - self.t0, p.dur32()))
    }

    /// Position at time `t` \[s\] as a joint computes it, not clamped (the
    /// encoder checks samples a little past a knot too): within the
    /// segment, the position of [`Self::eval`] bit for bit.
    #[inline]
    pub fn pos_at(&self, t: f64) -> f64 {
        let p = Prepared::new(self);
        p.pos(crate::poly32::tau(t - self.t0, p.dur32()))
    }

    /// The end state, which the next segment inherits (as a joint computes
    /// it).
    pub fn end_state(&self) -> State {
        Prepared::new(self).state(1.0)
    }
}

#[cfg(test)]
mod one_pass_tests {
    use super::*;

    #[test]
    fn one_pass_evaluation_is_bit_identical_to_basis_sums() {
        let mut x = 0x1234_5678_9ABC_DEF0u64;
        let mut rnd = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        for cont in [Continuity::C0, Continuity::C1, Continuity::C2] {
            for _ in 0..2000 {
                let mut seg = Segment::hold(
                    0.3,
                    0.05 + rnd(),
                    State {
                        p: rnd(),
                        v: rnd() - 0.5,
                        a: rnd() - 0.5,
                    },
                    cont,
                );
                seg.n = (rnd() * MAX_COEFS as f64) as usize;
                for c in seg.c.iter_mut() {
                    *c = rnd() - 0.5;
                }
                let tau = rnd() * 1.2 - 0.1;
                let r = cont.order();
                let t = seg.dur;
                let (v0, a0) = (seg.start.v * t, seg.start.a * t * t);
                let mut q = seg.start.p + v0 * tau + 0.5 * a0 * tau * tau;
                let mut dq = v0 + a0 * tau;
                let mut ddq = a0;
                for i in 0..seg.n {
                    let (b, db, ddb) = basis(r, i, tau);
                    q += seg.c[i] * b;
                    dq += seg.c[i] * db;
                    ddq += seg.c[i] * ddb;
                }
                let (a, b, c) = seg.eval_tau_f64(tau);
                assert_eq!(
                    (a.to_bits(), b.to_bits(), c.to_bits()),
                    (q.to_bits(), dq.to_bits(), ddq.to_bits())
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A warped segment keeps its inherited start state (position,
    /// velocity, acceleration: continuity at the join), its derivatives
    /// are those of its position (finite differences), `pos_tau` is
    /// `eval_tau`'s position bit for bit, and warp −1 from rest starts at
    /// rest, warp +1 ends at rest.
    #[test]
    fn warped_segments_keep_the_start_state_and_their_derivatives() {
        for cont in [Continuity::C1, Continuity::C2] {
            for k in [-8i32, -7, -3, 2, 7, 8] {
                let rest = k == -8;
                let start = if rest {
                    State::default()
                } else {
                    State {
                        p: 0.3,
                        v: -0.7,
                        a: 1.9,
                    }
                };
                let mut seg = Segment::hold(0.0, 0.4, start, cont);
                seg.warp = f64::from(k) / 8.0;
                seg.n = cont.order() + 4;
                for (i, c) in seg.c.iter_mut().enumerate().take(seg.n) {
                    *c = 0.01 * (i as f64 + 1.0) * if i % 2 == 0 { 1.0 } else { -0.5 };
                }
                let s0 = seg.eval(0.0);
                assert_eq!(s0.p, start.p);
                // The joint's arithmetic carries v and a in f32.
                assert!(
                    (s0.v - start.v).abs() <= 1e-6,
                    "k {k}: v {} vs {}",
                    s0.v,
                    start.v
                );
                if cont == Continuity::C2 {
                    assert!(
                        (s0.a - start.a).abs() <= 1e-5,
                        "k {k}: a {} vs {}",
                        s0.a,
                        start.a
                    );
                }
                for i in 1..20 {
                    let tau = i as f64 / 20.0;
                    let h = 1e-5;
                    let (q, dq, ddq) = seg.eval_tau_f64(tau);
                    assert_eq!(q.to_bits(), seg.pos_tau_f64(tau).to_bits());
                    let (qp, qm) = (seg.pos_tau_f64(tau + h), seg.pos_tau_f64(tau - h));
                    assert!((dq - (qp - qm) / (2.0 * h)).abs() <= 1e-6, "k {k} τ {tau}");
                    assert!(
                        (ddq - (qp - 2.0 * q + qm) / (h * h)).abs() <= 1e-3,
                        "k {k} τ {tau}"
                    );
                }
                if k == 8 {
                    assert_eq!(seg.end_state().v, 0.0);
                }
            }
        }
    }

    /// A time law maps 0 to 0 and 1 to 1 exactly, its speed is continuous
    /// at the knots and positive between them, its derivatives are those
    /// of its values; a segment on it keeps the inherited start position
    /// and (under C1) velocity, and `pos_tau` is `eval_tau`'s position bit
    /// for bit.
    #[test]
    fn time_laws_are_exact_at_the_ends_c1_at_the_knots_and_keep_the_start() {
        let laws = [
            Law {
                ta: 900,
                te: 1000,
                s0: 40,
                s1: 7,
            },
            Law {
                ta: 0,
                te: 2000,
                s0: 0,
                s1: 0,
            },
            Law {
                ta: 4095,
                te: 0,
                s0: 16384,
                s1: 0,
            },
            Law {
                ta: 1,
                te: 4095,
                s0: 0,
                s1: 512,
            },
            Law {
                ta: 2048,
                te: 2048,
                s0: 3,
                s1: 16384,
            },
            Law {
                ta: 0,
                te: 0,
                s0: 0,
                s1: 0,
            },
        ];
        for law in laws {
            assert!(law.is_valid(), "{law:?}");
            assert_eq!(law.at(0.0).0, 0.0, "{law:?}");
            assert_eq!(law.at(1.0).0, 1.0, "{law:?}");
            let k = f64::from(LAW_KNOT_UNIT);
            for knot in [f64::from(law.ta) / k, 1.0 - f64::from(law.te) / k] {
                let (a, b) = (law.at(knot - 1e-9), law.at(knot + 1e-9));
                // Over 2e-9 the speed changes by at most |u''|·2e-9.
                let slope = a.2.abs().max(b.2.abs());
                assert!(
                    (a.0 - b.0).abs() < 1e-8 && (a.1 - b.1).abs() <= 1e-12 + 2.1e-9 * slope,
                    "{law:?} at {knot}"
                );
            }
            for i in 1..200 {
                let tau = i as f64 / 200.0;
                let (u, du, _) = law.at(tau);
                assert!(du > 0.0 && (0.0..=1.0).contains(&u), "{law:?} τ {tau}");
                let h = 1e-6;
                let fd = (law.at(tau + h).0 - law.at(tau - h).0) / (2.0 * h);
                assert!((du - fd).abs() <= 1e-5, "{law:?} τ {tau}: {du} vs {fd}");
            }
            for cont in [Continuity::C0, Continuity::C1] {
                let start = State {
                    p: 0.3,
                    v: -0.7,
                    a: 1.9,
                };
                let mut seg = Segment::hold(0.0, 2.0, start, cont);
                seg.law = Some(law);
                seg.n = cont.order() + 5;
                for (i, c) in seg.c.iter_mut().enumerate().take(seg.n) {
                    *c = 0.02 * (i as f64 + 1.0) * if i % 2 == 0 { 1.0 } else { -0.5 };
                }
                let s0 = seg.eval(0.0);
                assert_eq!(s0.p, start.p);
                let slow = law.ta > 0 && law.s0 == 0;
                if cont == Continuity::C1 && !slow {
                    assert!(
                        (s0.v - start.v).abs() <= 1e-6,
                        "{law:?}: v {} vs {}",
                        s0.v,
                        start.v
                    );
                }
                for i in 0..=50 {
                    let tau = i as f64 / 50.0;
                    assert_eq!(
                        seg.eval_tau_f64(tau).0.to_bits(),
                        seg.pos_tau_f64(tau).to_bits()
                    );
                }
            }
        }
        assert!(!Law {
            ta: 3000,
            te: 2000,
            s0: 0,
            s1: 0
        }
        .is_valid());
        assert!(!Law {
            ta: 10,
            te: 10,
            s0: LAW_SPEED_UNIT + 1,
            s1: 0
        }
        .is_valid());
        assert!(!Law {
            ta: 0,
            te: 10,
            s0: 5,
            s1: 0
        }
        .is_valid());
    }

    #[test]
    fn pos_tau_is_eval_tau_position_bit_for_bit_and_basis_values_agree() {
        for r in 0..3 {
            for k in 0..=200 {
                let tau = k as f64 / 200.0 + if k % 7 == 3 { 1e-3 } else { 0.0 };
                let mut row = [0.0; MAX_COEFS];
                let n = r + 1 + MAX_BUBBLES;
                basis_values(r, tau, &mut row[..n]);
                for (i, &v) in row.iter().enumerate().take(n) {
                    let b = basis(r, i, tau).0;
                    assert!((v - b).abs() <= 1e-14, "r {r} i {i} τ {tau}: {v} vs {b}");
                }
                let cont = Continuity::from_order(r as u8).unwrap();
                let mut seg = Segment::hold(
                    0.3,
                    0.25,
                    State {
                        p: 0.1,
                        v: -0.4,
                        a: 2.0,
                    },
                    cont,
                );
                seg.n = n;
                for (i, c) in seg.c.iter_mut().enumerate().take(n) {
                    *c = 0.01 * (i as f64 + 1.0) * if i % 2 == 0 { 1.0 } else { -1.0 };
                }
                assert_eq!(
                    seg.pos_tau_f64(tau).to_bits(),
                    seg.eval_tau_f64(tau).0.to_bits()
                );
            }
        }
    }
}
