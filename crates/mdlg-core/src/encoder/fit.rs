//! One joint's cheapest passing block over one interval: the fit
//! (normal equations grown one term at a time on the shared
//! [`Design`], solved by Cholesky), then quantisation at the coarsest step
//! that still meets `tol` at every sample as the joint rebuilds the block
//! ([`quantise_and_check`]), with the Golomb orders that code it shortest.
//! Bubble blocks, learned-atom blocks, warped blocks, blocks on a row's
//! time law and residuals on a prediction all pass through the same check.

use super::design::{dot4, Cols, Design, Scratch, DESIGN_ROWS};
use super::params::{Effort, EncoderParams};
use crate::bits::signed_eg_len;
use crate::linalg::{cholesky_back, cholesky_solve};
use crate::poly::{Law, Segment, State, MAX_BUBBLES, MAX_COEFS};
use crate::poly32::Prepared;
use crate::stream::{
    block_segment, decay_shift, Block, LearnedAtoms, StreamConfig, MAX_DECAY, MAX_STEP_EXP,
    MAX_WARP,
};
use alloc::boxed::Box;
use alloc::vec::Vec;

/// Bits a warped block must save over the unwarped one to be taken.
const WARP_MARGIN: u32 = 3;

/// A state counts as at rest below these speeds (velocity \[rad/s\],
/// acceleration \[rad/s²\]); only from rest may a block take the full warp
/// −1, whose start ignores the inherited velocity.
const REST_V: f64 = 1e-9;
const REST_A: f64 = 1e-6;

/// Ridge added to the normal equations' diagonal (relative to its largest
/// entry) when they are singular or under-determined: it picks the
/// smallest-norm fit; the error check still decides.
const RIDGE: f64 = 1e-9;

/// One joint's samples `q[lo..hi]` fitted on the segment `t0 .. t0 + dur`
/// \[s\] from the inherited state `start`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Interval {
    pub lo: usize,
    pub hi: usize,
    pub t0: f64,
    pub dur: f64,
    pub start: State,
}

/// What a block's basis runs on: a time warp in eighths (0: none) or the
/// row's time law (then the warp is 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Shape {
    pub warp: i8,
    pub law: Option<Law>,
}

impl Shape {
    /// Plain τ: no warp, no law.
    pub const PLAIN: Self = Self { warp: 0, law: None };

    /// A block on the row's time law.
    pub fn law(law: Law) -> Self {
        Self {
            warp: 0,
            law: Some(law),
        }
    }
}

impl Shape {
    /// The warp `a` of this shape's blocks (`warp / MAX_WARP`).
    pub fn warp_a(self) -> f64 {
        f64::from(self.warp) / f64::from(MAX_WARP)
    }
}

/// Fits blocks for one row search; keeps the designs of the intervals it
/// has seen (every joint fitted over one interval shares one).
pub(super) struct Fitter<'a> {
    cfg: StreamConfig,
    tol: f64,
    max_bubbles: usize,
    pull_growth: f64,
    t: &'a [f64],
    /// One past the last sample of the current look-ahead window.
    pub window_hi: usize,
    /// `t` is the whole trajectory (not the samples an online encoder has
    /// received so far): its last sample is the trajectory's end.
    pub complete: bool,
    scratch: Scratch,
    atoms: Option<LearnedAtoms>,
    designs: Vec<Box<Design>>,
    /// Emptied designs whose buffers are reused.
    spare: Vec<Box<Design>>,
    index: alloc::collections::BTreeMap<DesignKey, usize>,
    design_rows: usize,
    /// [`Effort::Fast`]: take the first passing number of terms.
    fast: bool,
    /// Try warped blocks (in streams with warps); off while a look-ahead
    /// (per-joint or shared spans) only estimates the rate of the segment
    /// or row that would follow.
    pub try_warps: bool,
    /// The joint's prediction from earlier joints (coefficients, warp,
    /// law; start state unused): blocks are residuals on it.
    pub pred: Option<Segment>,
}

/// Keeps the spare designs' buffers within twice [`DESIGN_ROWS`] rows in
/// all, freeing the largest first: each keeps the capacity of the longest
/// interval it ever held, so without a bound the pool grows with the
/// trajectory (the encoder's memory did: 574 MB for a 60 s file, 291 MB
/// for 10 s).
fn trim_spare(spare: &mut Vec<Box<Design>>) {
    let budget = 2 * DESIGN_ROWS;
    let mut total: usize = spare.iter().map(|d| d.rows_capacity()).sum();
    if total <= budget {
        return;
    }
    spare.sort_by_key(|d| d.rows_capacity());
    while total > budget {
        match spare.pop() {
            Some(d) => total -= d.rows_capacity(),
            None => break,
        }
    }
}

/// A design's identity: first sample, end sample, start and duration (as
/// bits), warp and law (packed; 0 for none).
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct DesignKey {
    lo: usize,
    hi: usize,
    t0: u64,
    dur: u64,
    warp: i8,
    law: u64,
}

/// Buffers a fitter leaves to the next one (the encoder makes one per row).
#[derive(Default)]
pub(super) struct Pool {
    designs: Vec<Box<Design>>,
    scratch: Scratch,
}

/// The cheapest passing block for one joint over one interval.
#[derive(Clone, Copy)]
pub(super) struct Choice {
    pub block: Block,
    pub bits: u32,
    pub end: State,
    /// The segment the joint plays.
    pub seg: Segment,
}

impl<'a> Fitter<'a> {
    /// A fitter over sample times `t` that reuses the buffers of `pool`.
    pub fn new(cfg: StreamConfig, p: &EncoderParams, t: &'a [f64], pool: Pool) -> Self {
        Self {
            cfg,
            tol: p.tol,
            max_bubbles: p.max_bubbles,
            pull_growth: p.end_pull_growth,
            t,
            window_hi: 0,
            complete: true,
            scratch: pool.scratch,
            atoms: p.atoms,
            designs: Vec::new(),
            spare: pool.designs,
            index: alloc::collections::BTreeMap::new(),
            design_rows: 0,
            fast: p.effort == Effort::Fast,
            try_warps: true,
            pred: None,
        }
    }

    /// The buffers, for the next fitter.
    pub fn into_pool(mut self) -> Pool {
        self.spare.append(&mut self.designs);
        trim_spare(&mut self.spare);
        Pool {
            designs: self.spare,
            scratch: self.scratch,
        }
    }

    /// The design of the interval's samples in `shape`.
    fn design(&mut self, iv: &Interval, shape: Shape) -> usize {
        let law = shape.law.map_or(0, |l| {
            1 << 63
                | u64::from(l.ta) << 48
                | u64::from(l.te) << 32
                | u64::from(l.s0) << 16
                | u64::from(l.s1)
        });
        let key = DesignKey {
            lo: iv.lo,
            hi: iv.hi,
            t0: iv.t0.to_bits(),
            dur: iv.dur.to_bits(),
            warp: shape.warp,
            law,
        };
        if let Some(&i) = self.index.get(&key) {
            return i;
        }
        if self.design_rows > DESIGN_ROWS {
            self.spare.append(&mut self.designs);
            trim_spare(&mut self.spare);
            self.index.clear();
            self.design_rows = 0;
        }
        let r = self.cfg.cont.order();
        let terms = super::design::Terms {
            r,
            nmax: r + 1 + self.max_bubbles,
            pull_growth: self.pull_growth,
        };
        let mut d = self.spare.pop().unwrap_or_default();
        d.reset(&self.t[iv.lo..iv.hi], (iv.t0, iv.dur), terms, shape);
        self.designs.push(d);
        self.design_rows += iv.hi - iv.lo;
        let i = self.designs.len() - 1;
        self.index.insert(key, i);
        i
    }

    /// Best block for the interval's samples of `q`: unwarped, and (in
    /// streams with warps) with the warp the data's end velocities suggest,
    /// whichever takes fewer bits.
    pub fn best_block(&mut self, q: &[f64], iv: Interval) -> Option<Choice> {
        let plain = self.best_block_in(q, iv, Shape::PLAIN);
        let (lo, hi) = (iv.lo, iv.hi);
        if !self.cfg.warps
            || !self.try_warps
            || plain.is_some_and(|c| c.block.n == 0)
            || hi < lo + 4
        {
            return plain;
        }
        // A motion q₀ + Δ·u(τ) has velocities Δ(1 + a) and Δ(1 − a) at its
        // ends: a from the data's end velocities.
        let t = self.t;
        let vs = (q[lo + 1] - q[lo]) / (t[lo + 1] - t[lo]);
        let ve = (q[hi - 1] - q[hi - 2]) / (t[hi - 1] - t[hi - 2]);
        let sum = vs + ve;
        if !(sum.is_finite() && crate::math::abs(sum) > 0.0) || vs * ve < 0.0 {
            return plain;
        }
        let a = (vs - ve) / sum;
        // Full warp −1 (u = τ² at the start) only from rest: it ignores the
        // inherited velocity.
        let at_rest =
            crate::math::abs(iv.start.v) <= REST_V && crate::math::abs(iv.start.a) <= REST_A;
        let eighths = f64::from(MAX_WARP);
        let lo_k = if at_rest { -eighths } else { -eighths + 1.0 };
        let k = crate::math::round(a * eighths).clamp(lo_k, eighths) as i8;
        if k == 0 {
            return plain;
        }
        let warped = self.best_block_in(q, iv, Shape { warp: k, law: None });
        match (plain, warped) {
            (Some(p), Some(w)) => Some(if w.bits + WARP_MARGIN < p.bits { w } else { p }),
            (p, w) => p.or(w),
        }
    }

    /// Best block in `shape`: a hold if it passes, else the bubble blocks
    /// over the number of terms, and (plain shape, matching atoms) the
    /// learned-atom blocks.
    pub fn best_block_in(&mut self, q: &[f64], iv: Interval, shape: Shape) -> Option<Choice> {
        let r = self.cfg.cont.order();
        let nmax = r + 1 + self.max_bubbles;
        let di = self.design(&iv, shape);
        let pred = self.pred;
        let plain = shape == Shape::PLAIN && pred.is_none();
        // The block's inherited part: the hold in `shape`, or the
        // prediction. A hold carries no warp or law: in a law row it is the
        // plain extrapolation, which the unwarped search already tried; a
        // predicted hold is the prediction alone (a warped hold is never
        // sent).
        let mut hold = Segment::hold(iv.t0, iv.dur, iv.start, self.cfg.cont);
        hold.warp = shape.warp_a();
        hold.law = shape.law;
        if let Some(ps) = &pred {
            hold.c = ps.c;
            hold.n = ps.n;
            hold.warp = ps.warp;
            hold.law = ps.law;
        }
        let design = &self.designs[di];
        let within = residuals(
            &design.tau32,
            &q[iv.lo..iv.hi],
            &hold,
            self.tol,
            &mut self.scratch.y,
        );
        let hold_bound = Prepared::new(&hold).rounding_bound();
        if (plain || pred.is_some()) && within {
            return Some(Choice {
                block: Block {
                    pred: pred.is_some(),
                    ..Block::default()
                },
                bits: 1 + u32::from(pred.is_some()),
                end: hold.end_state(),
                seg: hold,
            });
        }
        let targets = self.end_targets(q, &iv, &hold);
        let design = &mut self.designs[di];
        design.ensure_basis(r, r + 1, nmax);
        let pull = EndPull {
            targets,
            w: design.w,
            rows: design.pull,
            r,
        };
        let rules = Rules {
            cfg: &self.cfg,
            tol: self.tol,
            atoms: self.atoms.as_ref(),
        };
        let fit = BubbleFit {
            rules,
            iv: &iv,
            shape,
            pred: pred.as_ref(),
            nmax,
            fast: self.fast,
            hold_bound,
        };
        let mut best = fit.best(design, &self.scratch.y, q, &pull);
        if let Some(at) = self.atoms.filter(|a| usize::from(a.r) == r && plain) {
            // (Never with a prediction: `plain` excludes it.)
            let rules = Rules {
                atoms: Some(&at),
                ..rules
            };
            let sc = &mut self.scratch;
            let samples = Samples {
                tau: &design.tau,
                tau32: &design.tau32,
                q: &q[iv.lo..iv.hi],
                hold_bound,
            };
            atom_basis(&at, r, samples.tau, &mut sc.abasis);
            let m = sc.abasis.len();
            let n = r + 1 + usize::from(at.k).min(crate::stream::MAX_ATOMS);
            sc.acols.clear();
            for i in 0..n {
                sc.acols.extend(sc.abasis.iter().map(|b| b[i]));
            }
            let cols = Cols { v: &sc.acols, m };
            let bases = (&sc.abasis[..], cols, &sc.y[..]);
            let atoms = atom_blocks(&rules, &iv, samples, bases, &pull, &at);
            if let Some(c) = atoms {
                if best.is_none_or(|b| c.bits < b.bits) {
                    best = Some(c);
                }
            }
        }
        best
    }

    /// Data derivatives at the interval's last sample, as targets in τ
    /// units, minus what the extrapolated start state (`hold`) already
    /// gives there; zero where they cannot be taken.
    ///
    /// Centred at the row's last sample when the next sample lies in the
    /// look-ahead window (which the online encoder sees too), else at the
    /// second-to-last; short rows use the samples before them, so that
    /// even one-sample rows keep the inherited velocity on the data's
    /// (without it a run of one-tick C1 rows can diverge).
    fn end_targets(&self, q: &[f64], iv: &Interval, hold: &Segment) -> [f64; 2] {
        let (lo, hi, dur) = (iv.lo, iv.hi, iv.dur);
        let r = self.cfg.cont.order();
        if r >= 1 && self.complete && hi == self.t.len() && hi >= 4 && self.window_hi == hi {
            // The trajectory's last sample: one-sided second-order
            // differences there. The centred ones at the sample before it
            // miss the end velocity by about a·h, which the pull then
            // forces onto the fit: a whole lap's high-degree segment
            // stalled 1.5× over tol that way.
            let k = hi - 1;
            let h = self.t[k] - self.t[k - 1];
            let v = (3.0 * q[k] - 4.0 * q[k - 1] + q[k - 2]) / (2.0 * h);
            let a = (2.0 * q[k] - 5.0 * q[k - 1] + 4.0 * q[k - 2] - q[k - 3]) / (h * h);
            let (_, dq, ddq) = hold.eval_tau(1.0);
            return [v * dur - dq, a * dur * dur - ddq];
        }
        let k = if hi < self.window_hi {
            hi.wrapping_sub(1)
        } else {
            hi.wrapping_sub(2)
        };
        if r >= 1 && hi > lo && k >= 1 && k + 1 < self.t.len() && k < self.window_hi {
            let (t0_, t1_, t2_) = (self.t[k - 1], self.t[k], self.t[k + 1]);
            let (h0, h1) = (t1_ - t0_, t2_ - t1_);
            let v = ((q[k + 1] - q[k]) / h1 * h0 + (q[k] - q[k - 1]) / h0 * h1) / (h0 + h1);
            let a = 2.0 * ((q[k + 1] - q[k]) / h1 - (q[k] - q[k - 1]) / h0) / (h0 + h1);
            let (_, dq, ddq) = hold.eval_tau(1.0);
            [v * dur - dq, a * dur * dur - ddq]
        } else {
            [0.0; 2]
        }
    }
}

/// Fills `y` with the samples' residuals `q − hold` (`tau32`, `q`: the
/// interval's), the hold evaluated as the joint does (at the joint's τ),
/// and returns whether every one is within `tol`.
fn residuals(tau32: &[f32], q: &[f64], hold: &Segment, tol: f64, y: &mut Vec<f64>) -> bool {
    y.clear();
    Prepared::new(hold).pos_into(tau32, y);
    let mut within = true;
    for (yk, &qk) in y.iter_mut().zip(q) {
        *yk = qk - *yk;
        if crate::math::abs(*yk) > tol {
            within = false;
        }
    }
    within
}

/// What decides whether a quantised block passes: the stream's
/// configuration, the tolerance and the learned atoms the joints hold.
#[derive(Clone, Copy)]
struct Rules<'a> {
    cfg: &'a StreamConfig,
    tol: f64,
    atoms: Option<&'a LearnedAtoms>,
}

/// The samples a block must meet: normalised times and positions, and the
/// rounding bound of the residual targets (the inherited part evaluated as
/// the joint does, [`Prepared::rounding_bound`]).
#[derive(Clone, Copy)]
struct Samples<'a> {
    tau: &'a [f64],
    /// The joint's τ of the same samples ([`crate::poly32::tau`]).
    tau32: &'a [f32],
    q: &'a [f64],
    hold_bound: f64,
}

/// The soft pull of a block's end derivatives 1 ..= r towards the data's
/// own (finite differences at the last sample, [`Fitter::end_targets`]):
/// without it a row can end in a wild velocity or acceleration that the
/// next row, which must inherit it, cannot recover from. `rows` are the
/// basis functions' end derivatives, weighted by `w` (the design's).
struct EndPull {
    targets: [f64; 2],
    w: f64,
    rows: [[f64; MAX_COEFS]; 2],
    r: usize,
}

/// The bubble-block search of one interval in one shape.
struct BubbleFit<'a> {
    rules: Rules<'a>,
    iv: &'a Interval,
    shape: Shape,
    pred: Option<&'a Segment>,
    nmax: usize,
    /// Take the first passing number of terms.
    fast: bool,
    /// The residual targets' rounding bound ([`Samples::hold_bound`]).
    hold_bound: f64,
}

impl BubbleFit<'_> {
    /// The cheapest passing bubble block, over the number of terms.
    ///
    /// Normal equations, grown one term at a time: the system for n terms
    /// is the leading block of the one for n + 1 (each entry summed in the
    /// same order as a fresh accumulation would, so the result is
    /// bit-identical), and only the new row is accumulated. The Gram rows
    /// live in the shared design; the right-hand side is this joint's.
    fn best(&self, design: &mut Design, y: &[f64], q: &[f64], pull: &EndPull) -> Option<Choice> {
        let (r, nmax, iv) = (pull.r, self.nmax, self.iv);
        let m = design.tau.len();
        let mut best: Option<Choice> = None;
        let mut misses_after_pass = 0;
        let mut h_acc = [0.0; MAX_COEFS];
        let mut have = 0usize;
        // Where the last fit and the last quantised block missed: the
        // next number of terms most often misses there too.
        let (mut miss, mut qmiss) = (0, 0);
        for n in (r + 1)..=nmax {
            if m + 1 < n && best.is_some() {
                // Under-determined and a block already passed: more terms
                // only add bits.
                break;
            }
            design.ensure_basis(r, n, nmax);
            design.grow(n, r);
            // This joint's right-hand side, grown to `n` terms.
            while have < n {
                let i = have;
                let hi = &mut h_acc[i];
                *hi += dot4(design.cols().col(i), y);
                for (d, prow) in pull.rows.iter().enumerate().take(r) {
                    *hi += prow[i] * (pull.w * pull.targets[d]);
                }
                have += 1;
            }
            let Some(h) = solve_leading(design, &h_acc, n, m) else {
                continue;
            };
            // Fit error before quantisation: if it misses, no step can pass.
            if !fit_within(design.cols(), y, &h[..n], self.rules.tol, &mut miss) {
                continue;
            }
            let fitted = Fitted {
                h: &h,
                n,
                atoms: false,
                shape: self.shape,
                pred: self.pred,
            };
            let samples = Samples {
                tau: &design.tau,
                tau32: &design.tau32,
                q: &q[iv.lo..iv.hi],
                hold_bound: self.hold_bound,
            };
            let basis = (design.cols(), y);
            let cand = quantise_and_check(&self.rules, &fitted, samples, basis, (iv, &mut qmiss));
            let passed = cand.is_some();
            if let Some(c) = cand {
                if best.is_none_or(|b| c.bits < b.bits) {
                    best = Some(c);
                }
            }
            if passed {
                misses_after_pass = 0;
            } else if best.is_some() {
                misses_after_pass += 1;
            }
            // Past the first passing degree, more terms rarely save bits.
            if best.is_some() && (passed || misses_after_pass > 1) && (n > r + 2 || self.fast) {
                break;
            }
        }
        best
    }
}

/// Solves the design's normal equations for the first `n` terms with the
/// right-hand side `h_acc` (which holds at least `n` entries; the solve
/// works on a copy) by the design's shared Cholesky factor
/// ([`Design::factor`]). Fewer samples than coefficients (a short row
/// under C2), or samples that cannot separate the terms: a small ridge
/// picks the smallest-norm fit (on a copy of the matrix). `None` if even
/// that fails.
fn solve_leading(
    design: &mut Design,
    h_acc: &[f64; MAX_COEFS],
    n: usize,
    m: usize,
) -> Option<[f64; MAX_COEFS]> {
    let mut h = *h_acc;
    for v in h.iter_mut().skip(n) {
        *v = 0.0;
    }
    if m >= n {
        if let Some(l) = design.factor(n) {
            cholesky_back(l, &mut h, n);
            return Some(h);
        }
    }
    let mut g = design.g;
    h = *h_acc;
    for v in h.iter_mut().skip(n) {
        *v = 0.0;
    }
    let scale = (0..n).map(|i| g[i][i]).fold(0.0, f64::max).max(1e-300);
    for (i, gi) in g.iter_mut().enumerate().take(n) {
        gi[i] += RIDGE * scale;
    }
    cholesky_solve(&mut g, &mut h, n).then_some(h)
}

/// Per sample, the end-point terms' basis values followed by the first
/// `k` learned atoms' (each a fixed sum of bubbles).
fn atom_basis(at: &LearnedAtoms, r: usize, tau: &[f64], out: &mut Vec<[f64; MAX_COEFS]>) {
    let ka = usize::from(at.k).min(crate::stream::MAX_ATOMS);
    out.clear();
    for &tau in tau {
        let mut full = [0.0; MAX_COEFS];
        crate::poly::basis_values(r, tau, &mut full[..r + 1 + MAX_BUBBLES]);
        let mut row = [0.0; MAX_COEFS];
        row[..=r].copy_from_slice(&full[..=r]);
        for (m, a) in at.coef[..ka].iter().enumerate() {
            row[r + 1 + m] = a.iter().zip(&full[r + 1..]).map(|(c, v)| c * v).sum();
        }
        out.push(row);
    }
}

/// The cheapest passing atom block: the end-point terms plus the first
/// `ma` atoms, for each `ma`, on the basis of [`atom_basis`] (`abasis`)
/// with the residuals `y`.
fn atom_blocks(
    rules: &Rules<'_>,
    iv: &Interval,
    samples: Samples<'_>,
    (abasis, acols, y): (&[[f64; MAX_COEFS]], Cols<'_>, &[f64]),
    pull: &EndPull,
    at: &LearnedAtoms,
) -> Option<Choice> {
    let r = pull.r;
    let m = samples.tau.len();
    let ka = usize::from(at.k).min(crate::stream::MAX_ATOMS);
    let mut best: Option<Choice> = None;
    let (mut miss, mut qmiss) = (0, 0);
    for ma in 1..=ka {
        let n = r + 1 + ma;
        if m < n {
            break;
        }
        let mut g = [[0.0; MAX_COEFS]; MAX_COEFS];
        let mut h = [0.0; MAX_COEFS];
        for (b, &y) in abasis.iter().zip(y) {
            for i in 0..n {
                h[i] += b[i] * y;
                for k in 0..=i {
                    g[i][k] += b[i] * b[k];
                }
            }
        }
        // The end pull acts on the end-point terms only: atoms, sums of
        // bubbles, have no end derivatives up to order r.
        for (d, prow) in pull.rows.iter().enumerate().take(r) {
            for i in 0..=r {
                h[i] += prow[i] * (pull.w * pull.targets[d]);
                for k in 0..=i {
                    g[i][k] += prow[i] * prow[k];
                }
            }
        }
        if !cholesky_solve(&mut g, &mut h, n) {
            continue;
        }
        if !fit_within(acols, y, &h[..n], rules.tol, &mut miss) {
            continue;
        }
        let fit = Fitted {
            h: &h,
            n,
            atoms: true,
            shape: Shape::PLAIN,
            pred: None,
        };
        if let Some(c) = quantise_and_check(rules, &fit, samples, (acols, y), (iv, &mut qmiss)) {
            if best.is_none_or(|b| c.bits < b.bits) {
                best = Some(c);
            }
        }
    }
    best
}

/// Whether the unquantised fit `Σᵢ h[i]·basis_i[s]` is within `tol` of `y`
/// at every sample. `hint`: where to look first, and where the miss is.
fn fit_within(basis: Cols<'_>, y: &[f64], h: &[f64], tol: f64, hint: &mut usize) -> bool {
    match basis.first_miss(h, *hint, (y, tol), |_, _| false) {
        Some(s) => {
            *hint = s;
            false
        }
        None => true,
    }
}

/// A fitted block to quantise: coefficients `h[..n]` of bubble or atom
/// terms, in `shape`, as a residual on `pred` if any.
struct Fitted<'a> {
    h: &'a [f64; MAX_COEFS],
    n: usize,
    atoms: bool,
    shape: Shape,
    pred: Option<&'a Segment>,
}

/// The coarsest step at which the fitted coefficients still meet `tol` at
/// every sample, as the joint rebuilds the block, with the Golomb orders
/// that make it shortest. `basis` and `y`: the fit's basis values and
/// residual targets at the samples.
fn quantise_and_check(
    rules: &Rules<'_>,
    fit: &Fitted<'_>,
    samples: Samples<'_>,
    (basis, y): (Cols<'_>, &[f64]),
    (iv, miss): (&Interval, &mut usize),
) -> Option<Choice> {
    let (cfg, tol) = (rules.cfg, rules.tol);
    let (h, n, pred, law) = (fit.h, fit.n, fit.pred, fit.shape.law);
    // Rounding bound of the pre-check below against the joint's own
    // arithmetic: far above a few ulp of every term involved.
    let qmax = samples
        .q
        .iter()
        .fold(0.0f64, |a, &v| a.max(crate::math::abs(v)));
    for s in 0..=MAX_STEP_EXP {
        let step = cfg.step(s);
        let mut blk = Block {
            n: n as u8,
            s,
            k: 0,
            kb: 0,
            kd: 0,
            z: [0; MAX_COEFS],
            atoms: fit.atoms,
            // A predicted block's warp is its predictors'.
            warp: if pred.is_some() { 0 } else { fit.shape.warp },
            pred: pred.is_some(),
            profile: None,
        };
        let mut in_range = true;
        for i in 0..n {
            let z = crate::math::round(h[i] / step);
            // Out of the coded range (or NaN): the stream could not carry it.
            in_range &= crate::math::abs(z) <= crate::stream::MAX_COEF_MAGNITUDE as f64;
            blk.z[i] = z as i64;
        }
        if !in_range {
            return None;
        }
        // Check with the fit's own basis values (cheaper than the joint's
        // evaluation, which recomputes the basis). `slack` bounds the
        // rounding difference between the two by a wide margin, so an
        // error beyond tol + slack fails the joint's arithmetic too and one
        // within tol − slack passes it; only errors in between are decided
        // by evaluating the segment as the joint does. Decisions are
        // therefore those of the joint's arithmetic, sample by sample.
        let mut c = [0.0f64; MAX_COEFS];
        let mut csum = 0.0;
        for i in 0..n {
            c[i] = blk.z[i] as f64 * step;
            csum += crate::math::abs(c[i]);
        }
        let mut seg = block_segment(
            cfg,
            &blk,
            rules.atoms,
            law.as_ref(),
            (iv.t0, iv.dur),
            iv.start,
        );
        if let Some(ps) = pred {
            add_prediction(&mut seg, ps);
        }
        // The joint evaluates `seg` in f32 and `y` came from the hold in
        // f32: both rounding bounds, on top of the f64 pre-check's own.
        let prepared = Prepared::new(&seg);
        let slack =
            ROUNDING_SLACK * (1.0 + csum + qmax) + prepared.rounding_bound() + samples.hold_bound;
        // Looked for first where the previous step missed (whether one
        // misses does not depend on the order).
        let first_miss = basis.first_miss(&c[..n], *miss, (y, tol - slack), |s, f| {
            let (yk, tau, qk) = (y[s], samples.tau32[s], samples.q[s]);
            crate::math::abs(f - yk) <= tol + slack
                && crate::math::abs(prepared.pos(tau) - qk) <= tol
        });
        if let Some(s) = first_miss {
            *miss = s;
            continue;
        }
        set_orders(&mut blk, cfg);
        return Some(Choice {
            block: blk,
            bits: blk.bit_len_in(cfg, law.is_some() || pred.is_some()) + u32::from(pred.is_some()),
            end: seg.end_state(),
            seg,
        });
    }
    None
}

/// Relative bound on the rounding of the fit's own f64 evaluation of a
/// block (a few ulp of each term, with a wide margin); the joint's f32
/// rounding is bounded separately ([`Prepared::rounding_bound`]).
const ROUNDING_SLACK: f64 = 1e-12;

/// Adds a prediction's coefficients to a residual block's segment, which
/// then runs on the prediction's warp or law (what
/// [`crate::stream::predict`] does at the joint, for one predictor sum).
pub(super) fn add_prediction(seg: &mut Segment, ps: &Segment) {
    seg.warp = ps.warp;
    seg.law = ps.law;
    let n = ps.n.min(MAX_COEFS);
    for i in 0..n {
        seg.c[i] += ps.c[i];
    }
    seg.n = seg.n.max(n);
}

/// Sets the block's Golomb orders to the ones that code its coefficients
/// in the fewest bits: `k` for the end-point terms, and for the bubbles
/// `kb` (and, in a wide stream, the decay `kd`).
pub(super) fn set_orders(blk: &mut Block, cfg: &StreamConfig) {
    let r = cfg.cont.order();
    let n = usize::from(blk.n);
    let ends = &blk.z[..(r + 1).min(n)];
    blk.k = (0..=15u8)
        .min_by_key(|&k| {
            ends.iter()
                .map(|&z| signed_eg_len(z, u32::from(k)))
                .sum::<u32>()
        })
        .unwrap_or(0);
    blk.kb = 0;
    blk.kd = 0;
    if n <= r + 1 {
        return;
    }
    let bubbles = &blk.z[r + 1..n];
    let decays = if cfg.wide { MAX_DECAY } else { 0 };
    let mut best = (u32::MAX, 0, 0);
    for kd in 0..=decays {
        for kb in 0..=cfg.max_bubble_order() {
            let bits: u32 = bubbles
                .iter()
                .enumerate()
                .map(|(m, &z)| signed_eg_len(z, u32::from(kb).saturating_sub(decay_shift(kd, m))))
                .sum();
            if bits < best.0 {
                best = (bits, kb, kd);
            }
        }
    }
    blk.kb = best.1;
    blk.kd = best.2;
}

#[cfg(test)]
mod tests {
    use super::super::params::validate;
    use super::super::test_util::{move_, sampled};
    use super::*;
    use crate::stream::MAX_GOLOMB;

    /// The block's segment, rebuilt from the block alone as a joint does,
    /// evaluated at the interval's samples: the largest error.
    fn rebuilt_error(cfg: &StreamConfig, c: &Choice, t: &[f64], q: &[f64], iv: Interval) -> f64 {
        let seg = block_segment(cfg, &c.block, None, None, (iv.t0, iv.dur), iv.start);
        (iv.lo..iv.hi)
            .map(|k| crate::math::abs(seg.eval(t[k]).p - q[k]))
            .fold(0.0, f64::max)
    }

    fn interval(t: &[f64], lo: usize, hi: usize, start: State) -> Interval {
        Interval {
            lo,
            hi,
            t0: t[lo],
            dur: t[hi - 1] - t[lo],
            start,
        }
    }

    #[test]
    fn a_smooth_stretch_gets_a_block_within_tol_as_the_joint_rebuilds_it() {
        let traj = sampled(401, 1, |_, t| move_(t, 0.4, 0.8));
        for tol in [1e-4, 1e-5, 1e-6] {
            let p = EncoderParams {
                tol,
                warps: false,
                ..EncoderParams::DEFAULT
            };
            let cfg = validate(&traj, &p).unwrap();
            let (t, q) = (traj.times(), traj.joint(0));
            let mut f = Fitter::new(cfg, &p, t, Pool::default());
            f.window_hi = t.len();
            let iv = interval(t, 0, 201, State::default());
            let c = f.best_block(q, iv).expect("a block passes");
            assert!(c.block.n > 0, "the move is no hold");
            let e = rebuilt_error(&cfg, &c, t, q, iv);
            assert!(e <= tol, "tol {tol}: rebuilt error {e}");
            assert_eq!(c.bits, c.block.bit_len(&cfg), "bits as coded");
            // The segment handed back is the one the joint rebuilds.
            let seg = block_segment(&cfg, &c.block, None, None, (iv.t0, iv.dur), iv.start);
            assert_eq!(seg, c.seg);
        }
    }

    #[test]
    fn a_lap_that_ends_in_motion_is_one_block_to_its_last_sample() {
        // Three harmonics over an 8 s lap, cut mid-motion at both ends: one
        // high-degree block passes to the trajectory's last sample. With
        // the end velocity taken at the sample before the last (off by
        // a·h) the end pull held the fit over tol whatever the degree.
        let w = core::f64::consts::TAU / 8.0;
        let f = |t: f64| {
            0.6 * (w * t + 0.3).sin()
                + 0.2 * (2.0 * w * t + 1.1).sin()
                + 0.05 * (3.0 * w * t + 2.0).sin()
        };
        let df = |t: f64| {
            0.6 * w * (w * t + 0.3).cos()
                + 0.4 * w * (2.0 * w * t + 1.1).cos()
                + 0.15 * w * (3.0 * w * t + 2.0).cos()
        };
        let traj = sampled(8001, 1, |_, t| f(t));
        let p = EncoderParams {
            tol: 1e-5,
            max_bubbles: crate::poly::MAX_BUBBLES,
            max_ticks: 16_384,
            ..EncoderParams::DEFAULT
        };
        let cfg = validate(&traj, &p).unwrap();
        let (t, q) = (traj.times(), traj.joint(0));
        let mut fit = Fitter::new(cfg, &p, t, Pool::default());
        fit.window_hi = t.len();
        let start = State {
            p: q[0],
            v: df(0.0),
            a: 0.0,
        };
        let iv = interval(t, 0, t.len(), start);
        let c = fit.best_block(q, iv).expect("one block passes");
        let e = rebuilt_error(&cfg, &c, t, q, iv);
        assert!(e <= p.tol, "rebuilt error {e}");
    }

    #[test]
    fn a_tighter_tolerance_never_costs_fewer_bits() {
        let traj = sampled(301, 1, |_, t| move_(t, 0.3, 0.5));
        let bits = |tol: f64| {
            let p = EncoderParams {
                tol,
                warps: false,
                ..EncoderParams::DEFAULT
            };
            let cfg = validate(&traj, &p).unwrap();
            let mut f = Fitter::new(cfg, &p, traj.times(), Pool::default());
            f.window_hi = traj.len();
            let iv = interval(traj.times(), 0, 301, State::default());
            f.best_block(traj.joint(0), iv).unwrap().bits
        };
        assert!(bits(1e-6) > bits(1e-3));
    }

    #[test]
    fn data_that_stay_at_the_start_state_are_a_one_bit_hold() {
        let traj = sampled(100, 1, |_, _| 0.25);
        let p = EncoderParams::DEFAULT;
        let cfg = validate(&traj, &p).unwrap();
        let mut f = Fitter::new(cfg, &p, traj.times(), Pool::default());
        f.window_hi = traj.len();
        let start = State {
            p: 0.25,
            ..State::default()
        };
        let c = f
            .best_block(traj.joint(0), interval(traj.times(), 0, 100, start))
            .unwrap();
        assert_eq!((c.block.n, c.bits), (0, 1));
    }

    #[test]
    fn motion_too_fast_for_any_block_is_refused_not_approximated() {
        // A jump of 10¹⁴ tol within one tick: no coefficient in range fits.
        let traj = sampled(3, 1, |_, t| if t > 0.0015 { 1e8 } else { 0.0 });
        let p = EncoderParams {
            tol: 1e-6,
            ..EncoderParams::DEFAULT
        };
        let cfg = validate(&traj, &p).unwrap();
        let mut f = Fitter::new(cfg, &p, traj.times(), Pool::default());
        f.window_hi = traj.len();
        let iv = interval(traj.times(), 0, 3, State::default());
        assert!(f.best_block(traj.joint(0), iv).is_none());
    }

    #[test]
    fn golomb_orders_are_the_shortest() {
        let cfg = StreamConfig {
            joints: 1,
            cont: crate::poly::Continuity::C1,
            exp: -14,
            tick_us: 1000,
            span_k: 8,
            atoms: None,
            warps: false,
            laws: false,
            pred: crate::stream::Predictors::default(),
            wide: false,
            profiles: false,
        };
        let mut z = [0i64; MAX_COEFS];
        z[..6].copy_from_slice(&[900, -1200, 30, -7, 2, 1]);
        let mut blk = Block {
            n: 6,
            s: 2,
            z,
            ..Block::default()
        };
        set_orders(&mut blk, &cfg);
        let best = blk.bit_len(&cfg);
        for k in 0..=15 {
            for kb in 0..=MAX_GOLOMB {
                let other = Block { k, kb, ..blk };
                assert!(other.bit_len(&cfg) >= best, "k {k} kb {kb}");
            }
        }
        // Wide: a 4-bit order and a decay, each of the 256 codings no
        // shorter; on fast-falling bubbles the decay pays.
        let wide = StreamConfig { wide: true, ..cfg };
        let mut z = [0i64; MAX_COEFS];
        z[..12].copy_from_slice(&[
            9000, -12000, 60000, -30000, 9000, -4000, 1500, -600, 200, -90, 30, 9,
        ]);
        let mut blk = Block {
            n: 12,
            s: 0,
            z,
            ..Block::default()
        };
        set_orders(&mut blk, &wide);
        let best = blk.bit_len(&wide);
        assert!(
            blk.kd > 0 && blk.kb > MAX_GOLOMB,
            "kb {} kd {}",
            blk.kb,
            blk.kd
        );
        for k in 0..=15 {
            for kb in 0..=crate::stream::MAX_WIDE_GOLOMB {
                for kd in 0..=MAX_DECAY {
                    let other = Block { k, kb, kd, ..blk };
                    assert!(other.bit_len(&wide) >= best, "k {k} kb {kb} kd {kd}");
                }
            }
        }
    }
}
