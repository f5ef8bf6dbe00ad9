//! The segment evaluation every MDLg joint runs: the start position in f64
//! plus the segment's deviation from it in **single precision**, which a
//! drive MCU's FPU (Cortex-M4F, M7, R5) computes in hardware where f64
//! would be software.
//!
//! A [`Segment`] is prepared once ([`Prepared::new`]: its coefficients,
//! start terms and time law rounded to f32) and then evaluated at any
//! normalised time τ:
//!
//! ```text
//! Q(τ) = p₀ + D(u(τ)),   D(u) = V u + A u²/2 + Σᵢ cᵢ bᵢ(u)   (all in f32)
//! ```
//!
//! Everything that decides what a joint plays goes through this one
//! arithmetic: [`Segment::pos_tau`], [`Segment::eval`] and
//! [`Segment::end_state`] (the state the next segment inherits) are
//! `Prepared` evaluations, and the encoder checks every sample with
//! [`Segment::pos_tau`]. The tolerance guarantee therefore holds for what
//! the joint computes, bit for bit; host and firmware agree because IEEE
//! single and double precision round the same everywhere (Rust never fuses
//! a multiply and an add on its own).
//!
//! # Error bound
//! [`Prepared::rounding_bound`] bounds `|Q₃₂(τ) − Q(τ)|` for τ ∈ [0, 1],
//! where `Q` is the segment's exact polynomial at the exact τ: the f32
//! rounding of the coefficients, the start terms, τ itself ([`tau`]: a
//! few f32 ulp, times |dQ/dτ|), the basis recurrences and the sum: 4 × 2⁻²⁴
//! × (40 × the end-point and start terms' magnitudes + (12 + 3m) × bubble
//! m's + a slope term for τ). Over 320,000 evaluations of random segments
//! of every shape the worst error is 0.11 of it (`tests::the_bound_holds`
//! asserts ≤ 0.25). So a segment whose terms sum to 0.1 rad plays within
//! about 10⁻⁶ rad (bound) and typically 10⁻⁷ rad of its exact polynomial.
//! The encoder uses the bound only to decide which samples need the exact
//! check; the decision itself is the joint's arithmetic.
//!
//! Position continuity stays exact: `D(0) = 0` and, at τ = 1, every term but
//! the inherited ones and `H₀` is exactly 0 and `H₀(1) = 1` exactly in f32
//! too, and the next segment starts from the `p₀ + D(1)` this code returns.

use crate::poly::{
    JerkProfile, Law, Segment, State, LAW_KNOT_UNIT, LAW_SPEED_UNIT, MAX_COEFS, MAX_PHASES,
};

/// The normalised time a joint evaluates `elapsed` seconds into a segment
/// of duration `dur32` (`T` rounded to f32): `elapsed` rounded to f32 over
/// `dur32` (one f32 division, so τ = 1 exactly at `elapsed = T`), not
/// clamped. τ steps by about 2⁻²⁴ of the segment near its end (60 ns in a
/// 1 s segment). The encoder checks its samples at exactly these τ; a
/// joint clamps τ to \[0, 1\] ([`Segment::eval`]).
#[inline]
pub fn tau(elapsed: f64, dur32: f32) -> f32 {
    elapsed as f32 / dur32
}

/// [`tau`] clamped to \[0, 1\] (a NaN stays NaN): what a joint plays.
#[inline]
pub fn tau_clamped(elapsed: f64, dur32: f32) -> f32 {
    // Constant bounds: `clamp`'s check folds away.
    tau(elapsed, dur32).clamp(0.0, 1.0)
}

/// Legendre recurrence factors `(2n+1)/(n+1)` and `n/(n+1)` in f32 (for
/// every degree a [`Segment`] can hold: up to [`MAX_COEFS`] − 1 bubbles
/// under C0, though streams carry at most [`crate::poly::MAX_BUBBLES`]).
const LEGENDRE_AB: [(f32, f32); MAX_COEFS] = {
    let mut t = [(0.0f32, 0.0f32); MAX_COEFS];
    let mut n = 1;
    while n < MAX_COEFS {
        let nf = n as f64;
        t[n] = (
            ((2.0 * nf + 1.0) / (nf + 1.0)) as f32,
            (nf / (nf + 1.0)) as f32,
        );
        n += 1;
    }
    t
};

/// 2⁻²⁴: f32's unit roundoff is half of it.
const EPS32: f64 = 1.0 / 16_777_216.0;

/// A [`Law`] in the f32 form a joint evaluates: its knots, end speeds,
/// slopes and area, rounded once.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Law32 {
    ta: f32,
    td: f32,
    s0: f32,
    s1: f32,
    /// Slope of the speed on the ramp-up, and on the ramp-down (from the end).
    ga: f32,
    gd: f32,
    inv_area: f32,
    /// Area before τ = 0 on the cruise line (`u·A = kc + τ`), and the area
    /// of the ramp-down (`(1 − u)·A = ke + (td − τ)`).
    kc: f32,
    ke: f32,
    ramp_up: bool,
    ramp_down: bool,
}

impl Law32 {
    /// From the law's integer fields, in f32 (knots and speeds are exact:
    /// multiples of 2⁻¹² and 2⁻¹⁴).
    fn new(l: &Law) -> Self {
        let k = f32::from(LAW_KNOT_UNIT);
        let v = f32::from(LAW_SPEED_UNIT);
        let ta = f32::from(l.ta) / k;
        let te = f32::from(l.te) / k;
        let td = 1.0 - te;
        let s0 = if l.ta > 0 { f32::from(l.s0) / v } else { 1.0 };
        let s1 = if l.te > 0 { f32::from(l.s1) / v } else { 1.0 };
        let up = 0.5 * ta * (1.0 + s0);
        let down = 0.5 * te * (1.0 + s1);
        let area = up + (td - ta) + down;
        Self {
            ta,
            td,
            s0,
            s1,
            ga: if l.ta > 0 { (1.0 - s0) / ta } else { 0.0 },
            gd: if l.te > 0 { (1.0 - s1) / te } else { 0.0 },
            inv_area: 1.0 / area,
            kc: up - ta,
            ke: down,
            ramp_up: l.ta > 0,
            ramp_down: l.te > 0,
        }
    }

    /// `(u, du/dτ, d²u/dτ²)`; u(0) = 0 and u(1) = 1 exactly.
    #[inline]
    fn at(&self, tau: f32) -> (f32, f32, f32) {
        let ia = self.inv_area;
        if self.ramp_up && tau < self.ta {
            let f = self.s0 + self.ga * tau;
            (
                tau * (self.s0 + 0.5 * self.ga * tau) * ia,
                f * ia,
                self.ga * ia,
            )
        } else if self.ramp_down && tau > self.td {
            let w = 1.0 - tau;
            let f = self.s1 + self.gd * w;
            (
                1.0 - w * (self.s1 + 0.5 * self.gd * w) * ia,
                f * ia,
                -self.gd * ia,
            )
        } else if tau <= 0.5 {
            ((self.kc + tau) * ia, ia, 0.0)
        } else {
            (1.0 - (self.ke + (self.td - tau)) * ia, ia, 0.0)
        }
    }
}

/// How a segment's polynomial variable `u` follows τ.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Clock {
    /// u = τ.
    Plain,
    /// u = τ + a·τ(1 − τ).
    Warp(f32),
    /// A trapezoidal time law.
    Law(Law32),
}

/// A segment ready for single-precision evaluation (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prepared {
    p0: f64,
    inv_dur: f32,
    dur32: f32,
    shape: Shape,
}

/// What a prepared segment evaluates: its polynomial, or its jerk
/// profile's phases (one or the other, so a joint moves only the one it
/// has when a segment starts).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    Poly(Poly32),
    Profile(Phases32),
}

/// A segment's polynomial in f32: its clock, inherited start terms and
/// coefficients.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Poly32 {
    clock: Clock,
    /// Inherited start terms in `u`: `V` and `A/2`.
    vu: f32,
    au: f32,
    r: u8,
    n: u8,
    c: [f32; MAX_COEFS],
}

/// A [`JerkProfile`] ready for f32 evaluation: per phase its start
/// \[ticks\] and start state (relative to `p₀`, in ticks), from
/// [`JerkProfile::phase_states`] rounded to f32 once.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Phases32 {
    profile: JerkProfile,
    ticks: f32,
    d: [f32; MAX_PHASES],
    v: [f32; MAX_PHASES],
    /// Acceleration / 2.
    a2: [f32; MAX_PHASES],
    /// Jerk / 6.
    j6: [f32; MAX_PHASES],
}

impl Phases32 {
    fn new(pr: &JerkProfile, seg: &Segment) -> Self {
        let n = f64::from(pr.ticks);
        let tick = seg.dur / n;
        let st = pr.phase_states(seg.start.v * tick, seg.start.a * tick * tick);
        let mut p = Self {
            profile: *pr,
            ticks: pr.ticks as f32,
            d: [0.0; MAX_PHASES],
            v: [0.0; MAX_PHASES],
            a2: [0.0; MAX_PHASES],
            j6: [0.0; MAX_PHASES],
        };
        let jerk = f64::from(pr.jerk);
        for (k, &(d, v, a)) in st.iter().enumerate().take(usize::from(pr.n)) {
            p.d[k] = d as f32;
            p.v[k] = v as f32;
            p.a2[k] = (0.5 * a) as f32;
            p.j6[k] = (f64::from(pr.dir[k]) * jerk / 6.0) as f32;
        }
        p
    }

    /// `D` and its τ-derivatives at τ: the phase at `x = τ·ticks`, then
    /// `D = d + y(v + y(a/2 + y·j/6))` with `y` ticks into it.
    #[inline]
    fn dev<const DERIV: bool>(&self, tau: f32) -> (f32, f32, f32) {
        let x = tau * self.ticks;
        let (k, y) = self.profile.phase_at(x);
        let (v, a2, j6) = (self.v[k], self.a2[k], self.j6[k]);
        let q = self.d[k] + y * (v + y * (a2 + y * j6));
        if !DERIV {
            return (q, 0.0, 0.0);
        }
        let dq = v + y * (2.0 * a2 + y * (3.0 * j6));
        let ddq = 2.0 * a2 + y * (6.0 * j6);
        let n = self.ticks;
        (q, dq * n, ddq * n * n)
    }
}

impl Poly32 {
    /// `seg`'s polynomial terms rounded to f32 (three f64 multiplications,
    /// the rest in f32).
    fn new(seg: &Segment) -> Self {
        let n = seg.n.min(MAX_COEFS);
        let mut c = [0.0f32; MAX_COEFS];
        for (d, s) in c.iter_mut().zip(&seg.c[..n]) {
            *d = *s as f32;
        }
        let clock = match (&seg.law, seg.warp) {
            (Some(l), _) => Clock::Law(Law32::new(l)),
            (None, a) if a != 0.0 => Clock::Warp(a as f32),
            _ => Clock::Plain,
        };
        let r = seg.cont.order();
        // The inherited start terms per τ, then in u (see `poly`'s
        // `warped_start` and `Law::start_terms`: the same rules in f32).
        let dur = seg.dur;
        let v0 = (seg.start.v * dur) as f32;
        let a0 = (seg.start.a * dur * dur) as f32;
        let (vu, au) = match &clock {
            Clock::Plain => (v0, a0),
            Clock::Warp(a) => {
                let d = 1.0 + a;
                if d <= 0.0 {
                    (0.0, 0.0)
                } else {
                    let vu = v0 / d;
                    (vu, (a0 + 2.0 * a * vu) / (d * d))
                }
            }
            Clock::Law(l) => {
                let du = l.at(0.0).1;
                if r == 0 || du <= 0.0 {
                    (0.0, 0.0)
                } else {
                    (v0 / du, 0.0)
                }
            }
        };
        Self {
            clock,
            vu,
            au,
            r: r as u8,
            n: n as u8,
            c,
        }
    }

    /// `(u, du/dτ, d²u/dτ²)`.
    #[inline]
    fn u(&self, tau: f32) -> (f32, f32, f32) {
        match &self.clock {
            Clock::Plain => (tau, 1.0, 0.0),
            Clock::Warp(a) => (
                tau + a * tau * (1.0 - tau),
                1.0 + a - 2.0 * a * tau,
                -2.0 * a,
            ),
            Clock::Law(l) => l.at(tau),
        }
    }

    /// `D` and its first two τ-derivatives at τ (`DERIV` false: the
    /// position alone, by the same operations).
    #[inline]
    fn dev<const DERIV: bool>(&self, tau: f32) -> (f32, f32, f32) {
        self.dev_at::<DERIV>(self.u(tau))
    }

    /// [`Self::dev`] at a clock value `(u, du/dτ, d²u/dτ²)` already taken.
    #[inline]
    fn dev_at<const DERIV: bool>(&self, u: (f32, f32, f32)) -> (f32, f32, f32) {
        self.dev_lanes::<DERIV, 1>(&[u])[0]
    }

    /// [`Self::dev_at`] at `L` clock values at once: lane `l` runs exactly
    /// the f32 operations of a single evaluation at `us[l]`, in the same
    /// order ([`Lanes`]: each operation lane by lane), so every lane's
    /// result is bit for bit the single one's; the compiler keeps the lanes
    /// in vector registers, where a single evaluation waits on its
    /// recurrence's latency. `L = 1` is the single evaluation.
    #[inline]
    fn dev_lanes<const DERIV: bool, const L: usize>(
        &self,
        us: &[(f32, f32, f32); L],
    ) -> [(f32, f32, f32); L] {
        let (r, n) = (usize::from(self.r), usize::from(self.n));
        let u = Lanes::<L>(core::array::from_fn(|l| us[l].0));
        let mut q = u * (Lanes::splat(self.vu) + 0.5 * self.au * u);
        let (mut dq, mut ddq) = (Lanes::splat(0.0), Lanes::splat(0.0));
        if DERIV {
            dq = Lanes::splat(self.vu) + self.au * u;
            ddq = Lanes::splat(self.au);
        }
        for (e, &c) in self.c[..n.min(r + 1)].iter().enumerate() {
            let [b, db, ddb] = Lanes::per_lane(u, |u| endpoint::<DERIV>(r, e, u));
            q += c * b;
            if DERIV {
                dq += c * db;
                ddq += c * ddb;
            }
        }
        if n > r + 1 {
            let [w, dw, ddw] = Lanes::per_lane(u, |u| bubble_weight::<DERIV>(r, u));
            let x = 2.0 * u - Lanes::splat(1.0);
            // Legendre values and x-derivatives, two back and one back.
            let (mut p0, mut d0, mut s0) =
                (Lanes::splat(1.0), Lanes::splat(0.0), Lanes::splat(0.0));
            let (mut p1, mut d1, mut s1) = (x, Lanes::splat(1.0), Lanes::splat(0.0));
            // One bubble's terms (the same operations for every m; a macro,
            // not a closure, so the sums stay in registers).
            macro_rules! add {
                ($c:expr, $pm:expr, $dm:expr, $sm:expr) => {
                    let (c, pm) = ($c, $pm);
                    q += c * (w * pm);
                    if DERIV {
                        let (ld, ls) = (2.0 * $dm, 4.0 * $sm);
                        dq += c * (dw * pm + w * ld);
                        ddq += c * (ddw * pm + 2.0 * dw * ld + w * ls);
                    }
                };
            }
            let bubbles = &self.c[r + 1..n];
            // P₀ and P₁, then the recurrence from P₂ on (no per-term
            // branch on m).
            add!(bubbles[0], p0, d0, s0);
            if let Some(&c) = bubbles.get(1) {
                add!(c, p1, d1, s1);
            }
            for (k, &c) in bubbles.iter().enumerate().skip(2).map(|(m, c)| (m - 1, c)) {
                let (a, b) = LEGENDRE_AB[k];
                let p2 = a * x * p1 - b * p0;
                let (mut d2, mut s2) = (Lanes::splat(0.0), Lanes::splat(0.0));
                if DERIV {
                    let odd = (2 * k + 1) as f32;
                    d2 = d0 + odd * p1;
                    s2 = s0 + odd * d1;
                }
                (p0, d0, s0, p1, d1, s1) = (p1, d1, s1, p2, d2, s2);
                add!(c, p1, d1, s1);
            }
        }
        let mut out = [(0.0, 0.0, 0.0); L];
        for (l, (o, &(_, du, ddu))) in out.iter_mut().zip(us).enumerate() {
            *o = if DERIV {
                (q.0[l], dq.0[l] * du, ddq.0[l] * du * du + dq.0[l] * ddu)
            } else {
                (q.0[l], 0.0, 0.0)
            };
        }
        out
    }

    /// The f32 part of [`Prepared::rounding_bound`] for a polynomial.
    fn rounding_bound(&self) -> f64 {
        let (vu, au) = (f64::from(self.vu), f64::from(self.au));
        let r = usize::from(self.r);
        let n = usize::from(self.n);
        // Σ |term| with each basis function's rounding amplification
        // (endpoint polynomials up to 31 ulp; P_m's recurrence about m),
        // and a bound on |dQ/du| for the rounding of τ and of u(τ).
        let mut mag = 4.0 * (crate::math::abs(vu) + crate::math::abs(au));
        let mut slope = crate::math::abs(vu) + crate::math::abs(au);
        for (i, &c) in self.c[..n].iter().enumerate() {
            let c = crate::math::abs(f64::from(c));
            if i <= r {
                mag += 40.0 * c;
                slope += 8.0 * c;
            } else {
                let m = (i - r - 1) as f64;
                // Beyond P₁₁ the recurrence's amplification grows faster
                // than linearly (seen on random segments up to P₁₉).
                let high = (m - 11.0).max(0.0);
                mag += (12.0 + 3.0 * m) * (1.0 + high) * c;
                slope += 4.0 * high * (m + 1.0) * (m + 2.0) * c;
                slope += (4.0 * (r as f64 + 2.0) + (m + 1.0) * (m + 2.0)) * c;
            }
        }
        // du/dτ: ≤ 1 + |a| for a warp, ≤ 1/area for a law (speeds ≤ 1).
        let du = match &self.clock {
            Clock::Plain => 1.0,
            Clock::Warp(a) => 1.0 + crate::math::abs(f64::from(*a)),
            Clock::Law(l) => f64::from(l.inv_area) * 1.001,
        };
        let tau_and_u = slope * (du + 8.0);
        4.0 * EPS32 * (mag + tau_and_u)
    }
}

impl Phases32 {
    /// The f32 part of [`Prepared::rounding_bound`] for a jerk profile:
    /// each phase's rounded start state and terms, summed by Horner over
    /// up to `ticks` ticks (and τ·ticks rounded).
    fn rounding_bound(&self) -> f64 {
        let n = f64::from(self.ticks);
        let mut worst = 0.0f64;
        for k in 0..usize::from(self.profile.n) {
            let (d, v) = (f64::from(self.d[k]), f64::from(self.v[k]));
            let (a2, j6) = (f64::from(self.a2[k]), f64::from(self.j6[k]));
            let abs = crate::math::abs;
            let (v, a2, j6) = (abs(v), abs(a2), abs(j6));
            let terms = abs(d) + n * (v + n * (a2 + n * j6));
            let slope = v + n * (2.0 * a2 + n * 3.0 * j6);
            worst = worst.max(terms + slope * n);
        }
        8.0 * EPS32 * worst
    }
}

impl Prepared {
    /// Rounds `seg`'s terms to f32 (once per segment): its polynomial's,
    /// or its jerk profile's phase states.
    pub fn new(seg: &Segment) -> Self {
        let shape = match &seg.profile {
            Some(pr) => Shape::Profile(Phases32::new(pr, seg)),
            None => Shape::Poly(Poly32::new(seg)),
        };
        Self {
            p0: seg.start.p,
            inv_dur: 1.0 / seg.dur as f32,
            dur32: seg.dur as f32,
            shape,
        }
    }

    /// `D` and its first two τ-derivatives at τ (`DERIV` false: the
    /// position alone, by the same operations).
    #[inline]
    fn dev<const DERIV: bool>(&self, tau: f32) -> (f32, f32, f32) {
        match &self.shape {
            Shape::Poly(p) => p.dev::<DERIV>(tau),
            Shape::Profile(ph) => ph.dev::<DERIV>(tau),
        }
    }

    /// Position at τ: `p₀ + D(τ)`.
    #[inline]
    pub fn pos(&self, tau: f32) -> f64 {
        self.p0 + f64::from(self.dev::<false>(tau).0)
    }

    /// [`Self::pos`] at each of `taus`, appended to `out`: the same
    /// arithmetic bit for bit, with the segment's kind and clock decided
    /// once for the slice rather than per sample (the encoder evaluates
    /// every candidate block's inherited part this way at every sample).
    pub fn pos_into(&self, taus: &[f32], out: &mut impl Extend<f64>) {
        let p0 = self.p0;
        match &self.shape {
            // The inherited part alone (a hold: most candidates' part): its
            // two terms (`dev_at`'s operations when it has no coefficients).
            Shape::Poly(p) if p.n == 0 && !matches!(p.clock, Clock::Law(_)) => {
                let (vu, half_au) = (p.vu, 0.5 * p.au);
                match p.clock {
                    Clock::Warp(a) => out.extend(taus.iter().map(|&t| {
                        let u = t + a * t * (1.0 - t);
                        p0 + f64::from(u * (vu + half_au * u))
                    })),
                    _ => out.extend(taus.iter().map(|&t| p0 + f64::from(t * (vu + half_au * t)))),
                }
            }
            Shape::Poly(p) => match p.clock {
                Clock::Plain => out.extend(
                    taus.iter()
                        .map(|&t| p0 + f64::from(p.dev_at::<false>((t, 1.0, 0.0)).0)),
                ),
                Clock::Warp(a) => out.extend(taus.iter().map(|&t| {
                    let u = t + a * t * (1.0 - t);
                    p0 + f64::from(p.dev_at::<false>((u, 0.0, 0.0)).0)
                })),
                Clock::Law(_) => out.extend(taus.iter().map(|&t| self.pos(t))),
            },
            Shape::Profile(_) => out.extend(taus.iter().map(|&t| self.pos(t))),
        }
    }

    /// Position, velocity and acceleration at τ (velocity and acceleration
    /// carry f32 precision).
    #[inline]
    pub fn state(&self, tau: f32) -> State {
        self.state_of(self.dev::<true>(tau))
    }

    /// [`Self::state`] at each of `taus`, bit for bit, evaluated side by
    /// side: a polynomial's lanes run its evaluation's operations together
    /// (vector registers on a host; on a scalar FPU this is `L` single
    /// evaluations' work at once, so a drive evaluates one τ per tick).
    /// A joint interpreter evaluates the coming ticks this way and keeps
    /// the states for when those τ come.
    #[inline]
    pub fn states<const L: usize>(&self, taus: &[f32; L]) -> [State; L] {
        match &self.shape {
            // Loops, not `array::from_fn`: its closure calls stay calls.
            Shape::Poly(p) => {
                let mut us = [(0.0, 0.0, 0.0); L];
                for (u, &t) in us.iter_mut().zip(taus) {
                    *u = p.u(t);
                }
                let devs = p.dev_lanes::<true, L>(&us);
                let mut out = [State::default(); L];
                for (o, &d) in out.iter_mut().zip(&devs) {
                    *o = self.state_of(d);
                }
                out
            }
            Shape::Profile(_) => core::array::from_fn(|l| self.state(taus[l])),
        }
    }

    /// The state from `(D, dD/dτ, d²D/dτ²)`.
    #[inline]
    fn state_of(&self, (q, dq, ddq): (f32, f32, f32)) -> State {
        let k = self.inv_dur;
        State {
            p: self.p0 + f64::from(q),
            v: f64::from(dq * k),
            a: f64::from(ddq * k * k),
        }
    }

    /// `(D, dD/dτ, d²D/dτ²)` at τ, in f32.
    #[inline]
    pub fn deviation(&self, tau: f32) -> (f32, f32, f32) {
        self.dev::<true>(tau)
    }

    /// The start position `p₀` (f64).
    pub fn start_position(&self) -> f64 {
        self.p0
    }

    /// `T` in f32 \[s\]: what a joint divides elapsed time by to get τ
    /// ([`tau`]).
    pub fn dur32(&self) -> f32 {
        self.dur32
    }

    /// A bound on `|pos(τ as f32) − Q(τ)|` over τ ∈ [0, 1] against the
    /// segment's exact polynomial (see the module docs).
    pub fn rounding_bound(&self) -> f64 {
        let f32_part = match &self.shape {
            Shape::Poly(p) => p.rounding_bound(),
            Shape::Profile(ph) => ph.rounding_bound(),
        };
        f32_part + 4.0 * f64::EPSILON * crate::math::abs(self.p0)
    }
}

/// `L` f32 values under one operation at a time: `a ⊙ b` is `a[l] ⊙ b[l]`
/// in every lane `l`, a scalar operand the same in each, so an expression
/// in `Lanes` is in every lane exactly that expression in f32 (no
/// reassociation, no fused multiply-add), and the compiler may keep the
/// lanes in one vector register.
#[derive(Debug, Clone, Copy)]
struct Lanes<const L: usize>([f32; L]);

impl<const L: usize> Lanes<L> {
    #[inline(always)]
    fn splat(x: f32) -> Self {
        Self([x; L])
    }

    /// A scalar function of three results, lane by lane.
    #[inline(always)]
    fn per_lane(self, f: impl Fn(f32) -> (f32, f32, f32)) -> [Self; 3] {
        let (mut a, mut b, mut c) = ([0.0; L], [0.0; L], [0.0; L]);
        for l in 0..L {
            (a[l], b[l], c[l]) = f(self.0[l]);
        }
        [Self(a), Self(b), Self(c)]
    }
}

macro_rules! lanes_op {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const L: usize> core::ops::$tr for Lanes<L> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                Self(core::array::from_fn(|l| self.0[l] $op o.0[l]))
            }
        }
    };
}
lanes_op!(Add, add, +);
lanes_op!(Sub, sub, -);
lanes_op!(Mul, mul, *);

impl<const L: usize> core::ops::Mul<Lanes<L>> for f32 {
    type Output = Lanes<L>;
    #[inline(always)]
    fn mul(self, o: Lanes<L>) -> Lanes<L> {
        Lanes(core::array::from_fn(|l| self * o.0[l]))
    }
}

impl<const L: usize> core::ops::AddAssign for Lanes<L> {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}

/// End-point term `e` for continuity `r` at t (scaled so max|Hₑ| = 1), in
/// factored forms that are exact at t = 0 and t = 1.
#[inline]
fn endpoint<const DERIV: bool>(r: usize, e: usize, t: f32) -> (f32, f32, f32) {
    let w = 1.0 - t;
    // The derivatives only when asked (the position alone is what the
    // encoder's check evaluates).
    macro_rules! d {
        ($a:expr, $b:expr) => {
            if DERIV {
                ($a, $b)
            } else {
                (0.0, 0.0)
            }
        };
    }
    match (r, e) {
        (0, _) => (t, 1.0, 0.0),
        (1, 0) => {
            let (a, b) = d!(6.0 * t * w, 6.0 - 12.0 * t);
            (t * t * (3.0 - 2.0 * t), a, b)
        }
        (1, _) => {
            const S: f32 = 6.75;
            let (a, b) = d!(S * t * (3.0 * t - 2.0), S * (6.0 * t - 2.0));
            (-S * t * t * w, a, b)
        }
        (_, 0) => {
            let (a, b) = d!(30.0 * t * t * w * w, 60.0 * t * w * (1.0 - 2.0 * t));
            (t * t * t * (10.0 + t * (-15.0 + 6.0 * t)), a, b)
        }
        (_, 1) => {
            const S: f32 = 81.0 / 16.0;
            let (a, b) = d!(
                -S * t * t * (5.0 * t - 6.0) * (3.0 * t - 2.0),
                12.0 * S * t * (5.0 * t - 2.0) * w
            );
            (-S * t * t * t * w * (4.0 - 3.0 * t), a, b)
        }
        (_, _) => {
            const S: f32 = (0.5 / 0.01728) as f32;
            let (a, b) = d!(
                -S * t * t * (5.0 * t - 3.0) * w,
                2.0 * S * t * (3.0 + t * (-12.0 + 10.0 * t))
            );
            (S * t * t * t * w * w, a, b)
        }
    }
}

/// The bubbles' weight `4^{r+1} (t(1 − t))^{r+1}` with its derivatives.
#[inline]
fn bubble_weight<const DERIV: bool>(r: usize, t: f32) -> (f32, f32, f32) {
    let u = t * (1.0 - t);
    let du = 1.0 - 2.0 * t;
    // k = r + 1 ∈ {1, 2, 3}: 4^k u^k, k 4^k u^(k-1) u', and the second.
    match r {
        0 => (4.0 * u, 4.0 * du, -8.0),
        1 => {
            let w = 16.0 * u * u;
            if !DERIV {
                return (w, 0.0, 0.0);
            }
            (w, 32.0 * u * du, 32.0 * (du * du - 2.0 * u))
        }
        _ => {
            let w = 64.0 * u * u * u;
            if !DERIV {
                return (w, 0.0, 0.0);
            }
            (w, 192.0 * u * u * du, 192.0 * u * (2.0 * du * du - 2.0 * u))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::poly::Continuity;
    use crate::stream::MAX_WARP;

    struct Rng(u64);
    impl Rng {
        fn f(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    fn random_segment(g: &mut Rng) -> Segment {
        let cont = [Continuity::C0, Continuity::C1, Continuity::C2][(g.f() * 3.0) as usize];
        let mut seg = Segment::hold(
            1.0 + 10.0 * g.f(),
            0.002 + 3.0 * g.f() * g.f(),
            State {
                p: 6.0 * (g.f() - 0.5),
                v: 4.0 * (g.f() - 0.5),
                a: 20.0 * (g.f() - 0.5),
            },
            cont,
        );
        seg.n = (g.f() * (MAX_COEFS as f64 + 1.0)) as usize;
        let scale = [1e-4, 1e-2, 0.3, 2.0][(g.f() * 4.0) as usize];
        for c in seg.c[..seg.n].iter_mut() {
            *c = scale * (g.f() - 0.5);
        }
        match (g.f() * 3.0) as usize {
            0 => {}
            1 if cont != Continuity::C2 => {
                let e = ((g.f() * 2.0 - 1.0) * f64::from(MAX_WARP)).round();
                seg.warp = e / f64::from(MAX_WARP);
            }
            _ if cont != Continuity::C2 => {
                let ta = (g.f() * 2000.0) as u16;
                let te = (g.f() * 2000.0) as u16;
                seg.law = Some(Law {
                    ta,
                    te,
                    s0: if ta > 0 { (g.f() * 16384.0) as u16 } else { 0 },
                    s1: if te > 0 { (g.f() * 16384.0) as u16 } else { 0 },
                });
            }
            _ => {}
        }
        seg
    }

    #[test]
    fn the_bound_holds() {
        let mut g = Rng(0x5EED_0F32_1234_5678);
        let mut worst_ratio = 0.0f64;
        for _ in 0..20_000 {
            let seg = random_segment(&mut g);
            let p = Prepared::new(&seg);
            for _ in 0..16 {
                let tau = g.f();
                let exact = seg.pos_tau_f64(tau);
                let e = crate::math::abs(p.pos(tau as f32) - exact);
                worst_ratio = worst_ratio.max(e / p.rounding_bound());
            }
        }
        // The margin the docs state: the bound is 4× the worst case seen.
        assert!(worst_ratio <= 0.25, "worst error / bound = {worst_ratio}");
        assert!(
            worst_ratio > 0.001,
            "the bound is not vacuous: {worst_ratio}"
        );
    }

    /// `pos_into` is `pos` at every τ, bit for bit, on every kind of
    /// segment (plain, warped, on a law; holds and blocks with terms).
    #[test]
    fn pos_into_is_pos_bit_for_bit() {
        let mut g = Rng(0x7A05_1170_0000_0001);
        let mut kinds = [0usize; 3];
        for _ in 0..5_000 {
            let mut seg = random_segment(&mut g);
            if g.f() < 0.3 {
                seg.n = 0;
            }
            kinds[usize::from(seg.warp != 0.0) + 2 * usize::from(seg.law.is_some())] += 1;
            let p = Prepared::new(&seg);
            let taus: alloc::vec::Vec<f32> =
                (0..40).map(|_| g.f() as f32).chain([0.0, 1.0]).collect();
            let mut out = alloc::vec::Vec::new();
            p.pos_into(&taus, &mut out);
            assert_eq!(out.len(), taus.len());
            for (&t, &x) in taus.iter().zip(&out) {
                assert_eq!(x.to_bits(), p.pos(t).to_bits(), "{seg:?} at {t}");
            }
        }
        assert!(
            kinds.iter().all(|&k| k > 500),
            "every clock tried: {kinds:?}"
        );
    }

    #[test]
    fn states_side_by_side_are_state_bit_for_bit() {
        let mut g = Rng(0x5EED_1A4E_0000_0017);
        // Bit for bit; a NaN is any NaN (its payload is the compiler's).
        let bits = |s: State| [s.p, s.v, s.a].map(|x| if x.is_nan() { 1 } else { x.to_bits() });
        for _ in 0..5_000 {
            let seg = random_segment(&mut g);
            let p = Prepared::new(&seg);
            let mut taus: [f32; 8] = core::array::from_fn(|_| g.f() as f32);
            // The ends, a τ an ulp from them, and a NaN in some lanes.
            taus[(g.f() * 8.0) as usize] =
                [0.0, 1.0, f32::EPSILON, 1.0 - f32::EPSILON / 2.0][(g.f() * 4.0) as usize];
            if g.f() < 0.1 {
                taus[(g.f() * 8.0) as usize] = f32::NAN;
            }
            let eight = p.states(&taus);
            let four = p.states(&[taus[0], taus[1], taus[2], taus[3]]);
            for (l, &t) in taus.iter().enumerate() {
                let one = bits(p.state(t));
                assert_eq!(bits(eight[l]), one, "{seg:?} at {t}");
                if l < 4 {
                    assert_eq!(bits(four[l]), one, "{seg:?} at {t}");
                }
            }
        }
    }

    #[test]
    fn ends_are_exact_and_derivatives_match_the_f64_polynomial() {
        let mut g = Rng(0xABCD_EF01_2345_6789);
        for _ in 0..5_000 {
            let seg = random_segment(&mut g);
            let p = Prepared::new(&seg);
            // D(0) = 0: the start position exactly.
            assert_eq!(p.pos(0.0), seg.start.p);
            assert_eq!(p.state(0.0).p, seg.start.p);
            // State and position agree bit for bit.
            let tau = g.f() as f32;
            assert_eq!(p.state(tau).p, p.pos(tau));
            // Derivatives: the f64 polynomial's within f32 rounding.
            let (_, dq, ddq) = seg.eval_tau_f64(f64::from(tau));
            let (_, dq32, ddq32) = p.deviation(tau);
            let scale = 1.0 + p.rounding_bound() * 1e7;
            assert!(
                crate::math::abs(f64::from(dq32) - dq)
                    <= 1e-3 * scale * (1.0 + crate::math::abs(dq))
            );
            assert!(
                crate::math::abs(f64::from(ddq32) - ddq)
                    <= 1e-2 * scale * (1.0 + crate::math::abs(ddq)),
                "{ddq32} vs {ddq}"
            );
        }
    }

    #[test]
    fn position_continuity_is_exact() {
        let mut g = Rng(0x0102_0304_0506_0708);
        for _ in 0..5_000 {
            let seg = random_segment(&mut g);
            let end = seg.end_state();
            let mut next = random_segment(&mut g);
            next.start = end;
            assert_eq!(next.pos_tau(0.0), end.p);
            assert_eq!(Prepared::new(&seg).pos(1.0), end.p);
        }
    }

    /// A random jerk profile of up to [`MAX_PHASES`] phases over up to 4096
    /// 1 ms ticks, from a random start state.
    fn random_profile(g: &mut Rng) -> Segment {
        use crate::poly::PHASE_UNIT;
        let ticks = 1 + (g.f() * 4095.0) as u32;
        let tick = 1e-3;
        let mut seg = Segment::hold(
            2.0 * g.f(),
            f64::from(ticks) * tick,
            State {
                p: 6.0 * (g.f() - 0.5),
                v: 2.0 * (g.f() - 0.5),
                a: 8.0 * (g.f() - 0.5),
            },
            Continuity::C2,
        );
        let n = 1 + (g.f() * MAX_PHASES as f64) as usize;
        let n = n.min(MAX_PHASES);
        let total = u64::from(ticks) * u64::from(PHASE_UNIT);
        let mut start = [0u32; MAX_PHASES];
        let mut dir = [0i8; MAX_PHASES];
        let mut pts: alloc::vec::Vec<u32> = (1..n)
            .map(|_| 1 + (g.f() * (total - 2) as f64) as u32)
            .collect();
        pts.sort_unstable();
        pts.dedup();
        let n = pts.len() + 1;
        start[1..n].copy_from_slice(&pts);
        for d in dir[..n].iter_mut() {
            *d = (g.f() * 3.0) as i8 - 1;
        }
        // 40–80 rad/s³ in rad per tick³.
        let jerk = ((40.0 + 40.0 * g.f()) * tick * tick * tick) as f32;
        seg.profile = Some(crate::poly::JerkProfile {
            jerk,
            n: n as u8,
            dir,
            start,
            ticks,
        });
        seg
    }

    /// The f32 evaluation of a jerk profile stays within its bound of the
    /// exact phases (f64), starts at its start position exactly, and its
    /// position, velocity and acceleration are continuous across every
    /// phase switch to f32 precision.
    #[test]
    fn jerk_profiles_follow_their_exact_phases() {
        use crate::poly::PHASE_UNIT;
        let mut g = Rng(0x0BAD_CAFE_F00D_5EED);
        let mut worst_ratio = 0.0f64;
        for _ in 0..3_000 {
            let seg = random_profile(&mut g);
            let pr = seg.profile.unwrap();
            assert!(pr.is_valid());
            let p = Prepared::new(&seg);
            assert_eq!(p.pos(0.0), seg.start.p);
            let bound = p.rounding_bound();
            for _ in 0..16 {
                let tau = g.f();
                let exact = seg.pos_tau_f64(tau);
                let e = crate::math::abs(p.pos(tau as f32) - exact);
                worst_ratio = worst_ratio.max(e / bound);
                let (_, dq, ddq) = seg.eval_tau_f64(tau);
                let st = p.state(tau as f32);
                let k = 1.0 / seg.dur;
                let scale = 1.0 + crate::math::abs(dq * k);
                assert!(crate::math::abs(st.v - dq * k) <= 1e-4 * scale);
                let ascale = 1.0 + crate::math::abs(ddq * k * k);
                assert!(crate::math::abs(st.a - ddq * k * k) <= 1e-3 * ascale);
            }
            // Across each switch: the two phases' polynomials agree there.
            for i in 1..usize::from(pr.n) {
                let x = pr.start[i] as f32 / PHASE_UNIT as f32;
                let tau = x / pr.ticks as f32;
                let after = p.state(tau);
                let eps = 1e-6f32.max(tau * 1e-6);
                let before = p.state(tau - eps);
                let dt = f64::from(eps) * seg.dur;
                let vmag = 1.0 + crate::math::abs(after.v);
                assert!(crate::math::abs(after.p - before.p) <= vmag * dt * 2.0 + 1e-5);
                assert!(crate::math::abs(after.v - before.v) <= 1e-3 * vmag + 8.0 * dt);
            }
        }
        // 0.14 seen: the bound is about 7× the worst case.
        assert!(worst_ratio <= 0.5, "worst error / bound = {worst_ratio}");
        assert!(
            worst_ratio > 1e-4,
            "the bound is not vacuous: {worst_ratio}"
        );
    }
}
