//! The default MDLg encoder: a guaranteed maximum error, continuity at
//! every join, and segment boundaries, degrees and precisions chosen to
//! minimise bits.
//!
//! **Guarantee.** For every joint `j` and every input sample `k`,
//! `|q̂ⱼ(tₖ) − qⱼ(tₖ)| ≤ tol`, where `q̂` is what [`StreamDecoder`](crate::stream::StreamDecoder) rebuilds
//! from the quantised rows, i.e. what a joint plays. The encoder does not
//! trust its own fit: every candidate block is quantised, turned into the
//! joint's [`Segment`] by the same code the joint runs, and checked at every
//! sample it covers: with the fit's basis values where the error lies more
//! than a rounding margin (10⁻¹² of the magnitudes involved) from `tol`, by
//! evaluating the segment exactly as the joint does where it lies closer.
//! A block that misses `tol` is rejected. A one-tick row
//! passes whenever its coefficients fit the coded range (its end-point
//! coefficient pins the next sample to within half a step ≤ tol/2); if not
//! even that holds (motion far too fast for the sampling at this `tol`),
//! encoding stops with [`EncodeError::Unencodable`]. No row that misses
//! `tol` is ever emitted.
//!
//! **Search.** Each joint has its own chain of segments; a row carries a
//! segment for every joint whose chain ends earliest (see
//! [`crate::stream`]). With shared spans ([`Spans::Shared`]) every row
//! carries all joints with one length: from the current knot, rows of
//! growing length are tried (×1.15 per try, plus lengths ending on likely
//! switch points); for each, every joint takes the cheapest passing block
//! over degree (number of bubble terms) and step; the row with the fewest
//! bits per tick wins. With per-joint spans ([`Spans::PerJoint`]) each
//! member joint runs the same search alone, in joint order, and a span equal
//! to the previous member's costs one bit. Bits, not coefficients, are the
//! cost; [`encode`] keeps the better of the two. [`Effort::Fast`] replaces
//! the candidate scan by a local search from the previous row's span
//! (shared spans only): three to five row fits per row instead of
//! sixty-odd, for more bits (figures in the README). Every joint fitted
//! over the same interval shares its basis values and Gram matrix.
//!
//! **Delay.** A segment never spans more than `max_ticks` ticks, and the
//! search at a knot looks at no sample beyond it: [`OnlineEncoder`] emits each
//! row at most `max_ticks` ticks of input after the row's start, and produces
//! the same rows as [`encode`] with the same [`Spans`] choice.

use crate::bits::seg_len;
use crate::poly::{basis, Continuity, Law, Segment, State, MAX_BUBBLES, MAX_COEFS};
use crate::stream::{
    block_segment, member_iter, predict, span_len, Block, LearnedAtoms, Predictors, Row, Schedule,
    StartRecord, StreamConfig, MAX_GOLOMB, MAX_JOINTS, MAX_STEP_EXP,
};
use crate::trajectory::Trajectory;
use alloc::vec::Vec;

/// Encoder parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncoderParams {
    /// Maximum error at every input sample \[rad\]. Default 1e-4.
    pub tol: f64,
    /// Continuity at joins. Default C1.
    pub continuity: Continuity,
    /// Most bubble terms per segment, 0 ..= 6. Default 6.
    pub max_bubbles: usize,
    /// Longest row \[ticks\]; also the online encoder's look-ahead. Default 4096.
    pub max_ticks: u32,
    /// Growth of the end-velocity pull with a block's length: the weight is
    /// `0.05·max(1, g·√m)` for `m` samples. A stronger pull keeps each row's
    /// end velocity (which the next row inherits) near the data's and saves
    /// bits: with the default 2, 20–27 % of the stream bits on `mdlg gen ptp`
    /// and `path` at 1e-4 rad against 0 (every block gets the weak pull).
    pub end_pull_growth: f64,
    /// How segment spans are chosen. Default [`Spans::Best`].
    pub spans: Spans,
    /// Per-joint spans: how many of the cheapest candidate segments (by bits
    /// per tick) are judged together with the best segment that would
    /// follow each, 1 ..= 64 (1: plain greedy). Default
    /// [`DEFAULT_LOOKAHEAD`].
    pub lookahead: usize,
    /// How hard the encoder searches. Default [`Effort::Best`].
    pub effort: Effort,
    /// Let blocks carry a time warp ([`crate::poly::warp`]) where it saves
    /// bits (full search only). Default true.
    pub warps: bool,
    /// Learned atoms the joints hold (sent beforehand as setup traffic);
    /// blocks use them where they take fewer bits than bubbles. Their `r`
    /// must match `continuity`. Default none.
    pub atoms: Option<LearnedAtoms>,
    /// Let rows carry a shared trapezoidal time law ([`crate::poly::Law`])
    /// where it saves bits (full search with shared spans and warps, C0
    /// and C1 only). Default true.
    pub laws: bool,
    /// Predict joints that move as a ±1 sum of earlier joints
    /// ([`Predictors`]; shared spans, offline only). Default true.
    pub predict: bool,
}

/// Samples up to this fraction of a tick after a segment's end are checked
/// against it too (see `Session::late`).
const LATE: f64 = 0.5;

/// Default [`EncoderParams::lookahead`]. Measured with `mdlg encode --json`
/// on `mdlg gen ptp|path|demo --seed 2|3` (sum of wire bits of the six, at
/// 1e-4 / 1e-5 rad): 1 → 125,516 / 203,735; 8 → 117,975 / 179,945; 12 →
/// 117,649 / 179,690; 16 → 118,105 / 180,791 (and every candidate, on seed
/// 1, worse than 8 at 60× the time): the greedy choice by rate alone lets a
/// joint end where its next segment gets expensive.
pub const DEFAULT_LOOKAHEAD: usize = 8;

/// How the encoder chooses segment spans (the stream format carries any).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Spans {
    /// Every joint's segments end at the same knots: each row carries every
    /// joint, with one span (planners switch all joints of a move at once).
    Shared,
    /// Each joint in turn takes the span that costs it the fewest bits per
    /// tick (joints that move independently).
    PerJoint,
    /// [`encode`] tries both and keeps the shorter stream;
    /// [`OnlineEncoder`], which cannot wait to compare, uses shared spans.
    Best,
}

/// How hard the encoder searches for the shortest stream. Both keep the
/// guarantee; they differ in bits and time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Effort {
    /// Every candidate row length (×1.15 steps and likely switch points)
    /// with the span mode of [`EncoderParams::spans`].
    #[default]
    Best,
    /// Shared spans only (whatever [`EncoderParams::spans`] says), found by
    /// a local search from the previous row's span: two orders of magnitude
    /// faster for some more bits (figures in the README). If its chain of
    /// rows gets stuck (no row passes), [`encode`] falls back to the full
    /// search; [`OnlineEncoder`] returns the error.
    Fast,
}

impl Default for EncoderParams {
    fn default() -> Self {
        Self {
            tol: 1e-4,
            continuity: Continuity::C1,
            max_bubbles: MAX_BUBBLES,
            max_ticks: 4096,
            end_pull_growth: END_PULL_SQRT,
            spans: Spans::Best,
            lookahead: DEFAULT_LOOKAHEAD,
            effort: Effort::Best,
            warps: true,
            atoms: None,
            laws: true,
            predict: true,
        }
    }
}

/// Why a trajectory could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// `tol` not finite and positive, or outside 2⁻⁶⁰ ..= 2⁶⁰ rad.
    #[error("tolerance {0} rad out of range")]
    BadTolerance(f64),
    /// More joints than a stream carries.
    #[error("{0} joints: a stream carries at most 8")]
    TooManyJoints(usize),
    /// The mean sample interval rounds to 0 µs or exceeds 1 s.
    #[error("mean sample interval {0} s out of range (1 µs ..= 1 s)")]
    BadSampleInterval(f64),
    /// A position beyond 2⁴⁰ quantisation units.
    #[error("joint {joint}: position out of the coded range")]
    PositionRange {
        /// Joint index.
        joint: usize,
    },
    /// A parameter out of range.
    #[error("parameter `{0}` out of range")]
    BadParameter(&'static str),
    /// No block meets `tol` for this joint at this knot, not even over one
    /// tick (a coefficient beyond the coded range: motion far too fast for
    /// the sample rate at this tolerance). Nothing that misses `tol` is
    /// ever emitted.
    #[error("joint {joint}: no segment meets the tolerance at tick {tick} (coefficients beyond the coded range)")]
    Unencodable {
        /// Joint index.
        joint: usize,
        /// Knot tick.
        tick: u64,
    },
}

/// An encoded trajectory: the start record and the rows.
#[derive(Debug, Clone, PartialEq)]
pub struct Encoded {
    /// Configuration and start positions.
    pub start: StartRecord,
    /// The rows, in order.
    pub rows: Vec<Row>,
    /// Time of the first sample \[s\]; the stream's t = 0.
    pub t0: f64,
    /// The learned atoms the stream's blocks may use (setup traffic).
    pub atoms: Option<LearnedAtoms>,
}

impl Encoded {
    /// Total bits of the start record and rows (before framing).
    pub fn bits(&self) -> u64 {
        u64::from(self.start.bit_len())
            + self
                .rows
                .iter()
                .map(|r| u64::from(r.bit_len(&self.start.config)))
                .sum::<u64>()
    }

    /// The stream's length \[ticks\]: where every joint's last segment ends.
    pub fn ticks(&self) -> u64 {
        let mut s = Schedule::new(self.start.config.joints);
        for r in &self.rows {
            s.advance(r);
        }
        s.horizon()
    }

    /// Rebuilds every joint at `times` \[s\] through [`StreamDecoder`](crate::stream::StreamDecoder), as a joint would.
    pub fn reconstruct(&self, times: &[f64]) -> Vec<Vec<f64>> {
        play_with(&self.start, &self.rows, self.atoms.as_ref(), self.t0, times)
    }
}

/// Plays a start record and rows through [`StreamDecoder`](crate::stream::StreamDecoder) (the joint-side
/// code) and samples every joint at `times` \[s\], which must be sorted. The
/// stream starts at `t0`; after its last segment each joint holds its end
/// state. Rows the decoder refuses (another stream's) are skipped.
pub fn play(start: &StartRecord, rows: &[Row], t0: f64, times: &[f64]) -> Vec<Vec<f64>> {
    play_with(start, rows, None, t0, times)
}

/// Each joint's segments, in order, as a joint decodes them from a start
/// record and rows (rows the decoder refuses are skipped): what
/// [`play_with`] samples, for a caller that evaluates them itself.
pub fn segments(
    start: &StartRecord,
    rows: &[Row],
    atoms: Option<&LearnedAtoms>,
    t0: f64,
) -> Vec<Vec<Segment>> {
    let n = usize::from(start.config.joints);
    let mut dec = crate::stream::StreamDecoder::new(t0);
    dec.start(start);
    let mut per: Vec<Vec<Segment>> = alloc::vec![Vec::new(); n];
    let mut segs =
        [Segment::hold(t0, start.config.tick(), State::default(), start.config.cont); MAX_JOINTS];
    for r in rows {
        if let Ok(m) = dec.row_with(r, atoms, &mut segs) {
            for j in member_iter(m, start.config.joints) {
                per[j].push(segs[j]);
            }
        }
    }
    per
}

/// [`play`] for a stream that may use learned atoms.
pub fn play_with(
    start: &StartRecord,
    rows: &[Row],
    atoms: Option<&LearnedAtoms>,
    t0: f64,
    times: &[f64],
) -> Vec<Vec<f64>> {
    let n = usize::from(start.config.joints);
    let mut per = segments(start, rows, atoms, t0);
    let mut fresh = crate::stream::StreamDecoder::new(t0);
    fresh.start(start);
    let mut out = alloc::vec![Vec::with_capacity(times.len()); n];
    for j in 0..n {
        if per[j].is_empty() {
            let hold = Segment::hold(
                t0,
                start.config.tick(),
                fresh.states()[j],
                start.config.cont,
            );
            per[j].push(hold);
        }
        let mut i = 0;
        for &t in times {
            while i + 1 < per[j].len() && t > per[j][i].t0 + per[j][i].dur + 1e-9 {
                i += 1;
            }
            out[j].push(per[j][i].eval(t).p);
        }
    }
    out
}

/// Solves `G x = h` for symmetric positive definite `G` (n ≤ MAX_COEFS) by
/// Cholesky factorisation in place. Returns false if `G` is not positive definite.
fn cholesky_solve(
    g: &mut [[f64; MAX_COEFS]; MAX_COEFS],
    h: &mut [f64; MAX_COEFS],
    n: usize,
) -> bool {
    if !cholesky(g, n) {
        return false;
    }
    cholesky_back(g, h, n);
    true
}

/// Cholesky factor `L` of the leading `n × n` block of `g` in place (the
/// lower triangle; only it is read). False if not positive definite.
pub(crate) fn cholesky(g: &mut [[f64; MAX_COEFS]; MAX_COEFS], n: usize) -> bool {
    for j in 0..n {
        let mut d = g[j][j];
        for k in 0..j {
            d -= g[j][k] * g[j][k];
        }
        if d <= g[j][j].abs() * 1e-14 || d <= 0.0 {
            return false;
        }
        let d = crate::math::sqrt(d);
        g[j][j] = d;
        for i in j + 1..n {
            let mut s = g[i][j];
            for k in 0..j {
                s -= g[i][k] * g[j][k];
            }
            g[i][j] = s / d;
        }
    }
    true
}

/// Solves `L Lᵀ x = h` in place with the factor of [`cholesky`].
pub(crate) fn cholesky_back(l: &[[f64; MAX_COEFS]; MAX_COEFS], h: &mut [f64; MAX_COEFS], n: usize) {
    for i in 0..n {
        let mut s = h[i];
        for k in 0..i {
            s -= l[i][k] * h[k];
        }
        h[i] = s / l[i][i];
    }
    for i in (0..n).rev() {
        let mut s = h[i];
        for k in i + 1..n {
            s -= l[k][i] * h[k];
        }
        h[i] = s / l[i][i];
    }
}

/// Weight of the end-derivative pseudo-observations, relative to one sample
/// (before [`EncoderParams::end_pull_growth`]).
const END_PULL: f64 = 0.05;
/// Default [`EncoderParams::end_pull_growth`]. Measured with
/// `mdlg encode --json` on the generated trajectories (`mdlg gen`): against
/// 0, 20–27 % fewer stream bits on `ptp` and `path` at 1e-4 rad, 13–22 % at
/// 1e-5 rad, 3 % on `demo`.
pub const END_PULL_SQRT: f64 = 2.0;

/// `Σₛ basis[s][i] · f(basis[s], s)` over the samples, in four interleaved
/// partial sums.
#[inline(always)]
fn dot4(basis: &[[f64; MAX_COEFS]], i: usize, f: impl Fn(&[f64; MAX_COEFS], usize) -> f64) -> f64 {
    let mut a = [0.0f64; 4];
    let mut chunks = basis.chunks_exact(4);
    let mut s = 0usize;
    for c in &mut chunks {
        a[0] += c[0][i] * f(&c[0], s);
        a[1] += c[1][i] * f(&c[1], s + 1);
        a[2] += c[2][i] * f(&c[2], s + 2);
        a[3] += c[3][i] * f(&c[3], s + 3);
        s += 4;
    }
    let mut r = (a[0] + a[1]) + (a[2] + a[3]);
    for (o, b) in chunks.remainder().iter().enumerate() {
        r += b[i] * f(b, s + o);
    }
    r
}

/// Scratch buffers reused across fits.
#[derive(Default)]
struct Scratch {
    y: Vec<f64>,
    abasis: Vec<[f64; MAX_COEFS]>,
}

/// What every joint's fit over one interval shares: the samples'
/// normalised times, their basis values and the Gram matrix of the
/// least-squares fit (with the end-pull rows), grown one term at a time.
/// Joints fitted over the same interval in one row search use one design,
/// so each is computed once instead of once per joint; every entry is
/// computed exactly as a fresh per-joint accumulation would, so the blocks
/// chosen are the same bit for bit.
#[derive(Default)]
struct Design {
    tau: Vec<f64>,
    /// Basis values per sample (`nmax` terms); empty until a joint needs them.
    basis: Vec<[f64; MAX_COEFS]>,
    /// Basis values computed per sample (the leading columns of `basis`).
    cols: usize,
    /// Per sample, the recurrence state after the last column computed.
    leg: Vec<[f64; 4]>,
    /// The blocks' time warp `a` (the basis runs on `u(τ)`).
    warp: f64,
    /// Or the row's time law.
    law: Option<Law>,
    g: [[f64; MAX_COEFS]; MAX_COEFS],
    have: usize,
    /// Weight of the end-pull rows and the rows themselves.
    w: f64,
    pull: [[f64; MAX_COEFS]; 2],
}

impl Design {
    /// Makes this the design of samples at times `t` on `(t0, dur)`,
    /// keeping the buffers' capacity.
    #[allow(clippy::too_many_arguments)]
    fn reset(
        &mut self,
        t: &[f64],
        t0: f64,
        dur: f64,
        r: usize,
        nmax: usize,
        pull_growth: f64,
        (warp, law): (f64, Option<Law>),
    ) {
        self.warp = warp;
        self.law = law;
        self.tau.clear();
        self.tau.extend(t.iter().map(|&x| (x - t0) / dur));
        self.basis.clear();
        self.leg.clear();
        self.cols = 0;
        let m = self.tau.len();
        // No pull under a time law: the end velocity is the path slope
        // times the law's end speed, which may be nearly 0 (a move that
        // brakes), and pulling it would distort the whole fit.
        let w = if law.is_some() {
            0.0
        } else {
            END_PULL * (pull_growth * crate::math::sqrt(m as f64)).max(1.0)
        };
        let mut pull = [[0.0; MAX_COEFS]; 2];
        // τ-derivatives at τ = 1 of each basis function of u(τ).
        let (_, du, ddu) = match &law {
            Some(l) => l.at(1.0),
            None => crate::poly::warp(warp, 1.0),
        };
        for (d, prow) in pull.iter_mut().enumerate().take(r) {
            for (i, v) in prow.iter_mut().enumerate().take(nmax) {
                let (_, b1, b2) = basis(r, i, 1.0);
                let (d1, d2) = if warp == 0.0 && law.is_none() {
                    (b1, b2)
                } else {
                    (b1 * du, b2 * du * du + b1 * ddu)
                };
                *v = w * if d == 0 { d1 } else { d2 };
            }
        }
        self.g = [[0.0; MAX_COEFS]; MAX_COEFS];
        self.have = 0;
        self.w = w;
        self.pull = pull;
    }

    /// Makes the first `n` basis values of every sample available: at
    /// first at least [`FIRST_COLS`], later at least three more at a time
    /// (most blocks need few terms; the recurrence resumes where it
    /// stopped, so no value is computed twice).
    fn ensure_basis(&mut self, r: usize, n: usize, nmax: usize) {
        if self.cols >= n {
            return;
        }
        let cols = if self.cols == 0 {
            n.max(FIRST_COLS)
        } else {
            n.max(self.cols + 3)
        }
        .min(nmax);
        let from = self.cols;
        self.basis.resize(self.tau.len(), [0.0; MAX_COEFS]);
        self.leg.resize(self.tau.len(), [0.0; 4]);
        let (a, law) = (self.warp, self.law);
        for ((row, st), &tau) in self.basis.iter_mut().zip(&mut self.leg).zip(&self.tau) {
            let u = match &law {
                Some(l) => l.at(tau).0,
                None if a == 0.0 => tau,
                None => crate::poly::warp(a, tau).0,
            };
            crate::poly::basis_values_from(r, u, &mut row[..cols], from, st);
        }
        self.cols = cols;
    }

    /// Accumulates the Gram rows up to `n` terms.
    fn grow(&mut self, n: usize, r: usize) {
        while self.have < n {
            let i = self.have;
            let gi = &mut self.g[i];
            // One entry at a time, four partial sums (independent
            // additions pipeline; one chain is latency-bound).
            for (k, g) in gi.iter_mut().enumerate().take(i + 1) {
                *g += dot4(&self.basis, i, |b, _| b[k]);
            }
            for prow in self.pull.iter().take(r) {
                for k in 0..=i {
                    gi[k] += prow[i] * prow[k];
                }
            }
            self.have += 1;
        }
    }
}

/// Basis values a design computes first (C1: the end-point terms and four
/// bubbles). Measured by instruction counts (callgrind) of the fast search
/// on a generated 20 s `ptp` trajectory: 4, 6, 8 and all are within 10 %.
const FIRST_COLS: usize = 6;

/// Bits a warped block must save over the unwarped one to be taken.
const WARP_MARGIN: u32 = 3;

/// Longest plain row the encoder emits (a law row may take up to
/// [`crate::stream::MAX_ROW_BITS`]): longer plain rows were measured not to
/// pay (see there), and the fast search's chains of rows are tuned to it.
const PLAIN_ROW_BITS: u32 = 480;

/// Ends of law rows closer than this \[ticks\] count as one.
const LAW_END_GAP: u64 = 8;

/// Most switch points inside a law row's span.
const LAW_MAX_SWITCHES: usize = 3;

/// Trial-fit RMS residual (in tol) beyond which a move's law search stops.
const LAW_GIVE_UP: f64 = 3.0;

/// A law row is tried only where it would replace at least this many rows
/// of the plain search's best span.
const LAW_MIN_ROWS: u64 = 3;

/// Shortest law row \[ticks\]: shorter moves are a row or two anyway.
const MIN_LAW_TICKS: u64 = 24;

/// Spans of the plain rows tried before a law row \[ticks\]: data that
/// begin in motion begin where no law from rest fits, so a short row takes
/// the joints from rest onto the path first, into the start state the law
/// asks for. The law's start is the more sensitive to that state's velocity
/// the slower it starts, so longer lead-ins are tried too.
const LAW_LEAD_INS: [u64; 11] = [0, 1, 2, 3, 4, 6, 8, 12, 16, 24, 32];

/// Error of a law row's start slope in `u` (in tol) that a lead-in row may
/// leave: the law row's terms all start with zero slope, so they absorb a
/// slope error `δ` only as well as polynomials vanishing to second order
/// approximate `δ·u` (about δ/n² for n terms), not exactly. Measured on
/// PVT5 at 0.004° (`cargo run --release --example encode_report`): 4 →
/// 852 stream bits (a 16-tick lead-in at step Q/64), 16 → 852, 32 → 815,
/// 48 → 799, 64 → 759 (4 ticks), 128 → 758; the guarantee does not rest
/// on it (every block is checked at every sample).
const LEAD_IN_SLOPE_TOL: f64 = 64.0;

/// Most bubbles of a lead-in row's blocks.
const LEAD_IN_BUBBLES: usize = 6;

/// Designs kept per row search before the cache is emptied (rows of basis
/// values: about 8 MB).
const DESIGN_ROWS: usize = 1 << 16;

struct Fitter<'a> {
    cfg: StreamConfig,
    tol: f64,
    max_bubbles: usize,
    pull_growth: f64,
    t: &'a [f64],
    /// One past the last sample of the current look-ahead window.
    window_hi: usize,
    scratch: Scratch,
    atoms: Option<LearnedAtoms>,
    designs: Vec<Design>,
    /// Emptied designs whose buffers are reused.
    spare: Vec<Design>,
    /// Interval (first sample, end sample, start, duration bits, warp, law) → design.
    index: alloc::collections::BTreeMap<(usize, usize, u64, u64, i8, u64), usize>,
    design_rows: usize,
    /// [`Effort::Fast`]: take the first passing number of terms.
    fast: bool,
    /// Try warped blocks (in streams with warps); off while the per-joint
    /// look-ahead only estimates the rate of the segment that would follow.
    try_warps: bool,
    /// The joint's prediction from earlier joints (coefficients, warp,
    /// law; start state unused): blocks are residuals on it.
    pred: Option<Segment>,
}

/// Buffers a fitter leaves to the next one (the encoder makes one per row).
#[derive(Default)]
struct Pool {
    designs: Vec<Design>,
    scratch: Scratch,
}

/// The cheapest passing block for one joint over one interval.
#[derive(Clone, Copy)]
struct Choice {
    block: Block,
    bits: u32,
    end: State,
    /// The segment the joint plays.
    seg: Segment,
}

impl<'a> Fitter<'a> {
    /// A fitter over sample times `t` that reuses the buffers of `pool`.
    fn new(cfg: StreamConfig, p: &EncoderParams, t: &'a [f64], pool: Pool) -> Self {
        Self {
            cfg,
            tol: p.tol,
            max_bubbles: p.max_bubbles,
            pull_growth: p.end_pull_growth,
            t,
            window_hi: 0,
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
    fn into_pool(mut self) -> Pool {
        self.spare.append(&mut self.designs);
        Pool {
            designs: self.spare,
            scratch: self.scratch,
        }
    }

    /// The design of samples `lo..hi` on the segment `(t0, dur)`.
    fn design(
        &mut self,
        (lo, hi): (usize, usize),
        t0: f64,
        dur: f64,
        warp: i8,
        law: Option<Law>,
    ) -> usize {
        let law_key = law.map_or(0, |l| {
            1 << 63
                | u64::from(l.ta) << 48
                | u64::from(l.te) << 32
                | u64::from(l.s0) << 16
                | u64::from(l.s1)
        });
        let key = (lo, hi, t0.to_bits(), dur.to_bits(), warp, law_key);
        if let Some(&i) = self.index.get(&key) {
            return i;
        }
        if self.design_rows > DESIGN_ROWS {
            self.spare.append(&mut self.designs);
            self.index.clear();
            self.design_rows = 0;
        }
        let r = self.cfg.cont.order();
        let nmax = r + 1 + self.max_bubbles;
        let mut d = self.spare.pop().unwrap_or_default();
        d.reset(
            &self.t[lo..hi],
            t0,
            dur,
            r,
            nmax,
            self.pull_growth,
            (f64::from(warp) / 8.0, law),
        );
        self.designs.push(d);
        self.design_rows += hi - lo;
        let i = self.designs.len() - 1;
        self.index.insert(key, i);
        i
    }

    /// Best block for samples `q[lo..hi]` on the segment `(t0, dur)` from
    /// `start`: unwarped, and (in streams with warps) with the warp the
    /// data's end velocities suggest, whichever takes fewer bits.
    fn best_block(
        &mut self,
        q: &[f64],
        lo: usize,
        hi: usize,
        t0: f64,
        dur: f64,
        start: State,
    ) -> Option<Choice> {
        let plain = self.best_block_warped(q, lo, hi, t0, dur, start, 0, None);
        if !self.cfg.warps
            || !self.try_warps
            || plain.is_some_and(|c| c.block.n == 0)
            || hi < lo + 4
        {
            return plain;
        }
        // A motion q₀ + Δ·u(τ) has velocities Δ(1 + a) and Δ(1 − a) at its
        // ends: a from the data's end velocities.
        let (t, ql) = (self.t, q);
        let vs = (ql[lo + 1] - ql[lo]) / (t[lo + 1] - t[lo]);
        let ve = (ql[hi - 1] - ql[hi - 2]) / (t[hi - 1] - t[hi - 2]);
        let sum = vs + ve;
        if !(sum.is_finite() && crate::math::abs(sum) > 0.0) || vs * ve < 0.0 {
            return plain;
        }
        let a = (vs - ve) / sum;
        // Full warp −1 (u = τ² at the start) only from rest: it ignores the
        // inherited velocity.
        let at_rest = crate::math::abs(start.v) <= 1e-9 && crate::math::abs(start.a) <= 1e-6;
        let lo_k = if at_rest { -8.0 } else { -7.0 };
        let k = crate::math::round(a * 8.0).clamp(lo_k, 8.0) as i8;
        if k == 0 {
            return plain;
        }
        let warped = self.best_block_warped(q, lo, hi, t0, dur, start, k, None);
        match (plain, warped) {
            (Some(p), Some(w)) => Some(if w.bits + WARP_MARGIN < p.bits { w } else { p }),
            (p, w) => p.or(w),
        }
    }

    /// Best block with warp `wk` (eighths; 0: none), or in a row with time
    /// law `law` (then `wk` is 0).
    #[allow(clippy::too_many_arguments)]
    fn best_block_warped(
        &mut self,
        q: &[f64],
        lo: usize,
        hi: usize,
        t0: f64,
        dur: f64,
        start: State,
        wk: i8,
        law: Option<Law>,
    ) -> Option<Choice> {
        let r = self.cfg.cont.order();
        let di = self.design((lo, hi), t0, dur, wk, law);
        let design = &mut self.designs[di];
        let sc = &mut self.scratch;
        sc.y.clear();
        let mut hold = Segment::hold(t0, dur, start, self.cfg.cont);
        hold.warp = f64::from(wk) / 8.0;
        hold.law = law;
        let pred = self.pred;
        if let Some(ps) = &pred {
            hold.c = ps.c;
            hold.n = ps.n;
            hold.warp = ps.warp;
            hold.law = ps.law;
        }
        let plain = wk == 0 && law.is_none() && pred.is_none();
        // A hold carries no warp or law: in a law row it is the plain
        // extrapolation, which the unwarped search already tried. A
        // predicted hold is the prediction alone.
        let mut hold_ok = plain || pred.is_some();
        if plain {
            // `hold.pos_tau(τ)`, operation for operation.
            let (v0, a0) = (start.v * dur, start.a * dur * dur);
            for (&tau, &qk) in design.tau.iter().zip(&q[lo..hi]) {
                let base = start.p + v0 * tau + 0.5 * a0 * tau * tau;
                sc.y.push(qk - base);
                if crate::math::abs(qk - base) > self.tol {
                    hold_ok = false;
                }
            }
        } else {
            // The inherited terms of a warped block (a warped hold is never
            // sent: holds carry no warp).
            for (&tau, &qk) in design.tau.iter().zip(&q[lo..hi]) {
                let y = qk - hold.pos_tau(tau);
                sc.y.push(y);
                if crate::math::abs(y) > self.tol {
                    hold_ok = false;
                }
            }
        }
        if hold_ok {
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
        let nmax = r + 1 + self.max_bubbles;
        design.ensure_basis(r, r + 1, nmax);
        let m = design.tau.len();
        // Data derivatives at the last sample, as targets in τ units, minus
        // what the extrapolated start state already gives there.
        let mut end_derivs = [0.0f64; 2];
        // Centred at the row's last sample when the next sample lies in the
        // look-ahead window (which the online encoder sees too), else at the
        // second-to-last; short rows use the samples before them, so that
        // even one-sample rows keep the inherited velocity on the data's
        // (without it a run of one-tick C1 rows can diverge).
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
            end_derivs = [v * dur - dq, a * dur * dur - ddq];
        }
        let mut best: Option<Choice> = None;
        let mut misses_after_pass = 0;
        // Normal equations, grown one term at a time: the system for n terms
        // is the leading block of the one for n + 1 (each entry summed in
        // the same order as a fresh accumulation would, so the result is
        // bit-identical), and only the new row is accumulated. The Gram
        // rows live in the shared design; the right-hand side is this
        // joint's.
        let mut h_acc = [0.0; MAX_COEFS];
        let mut have = 0usize;
        // Soft pull of the end derivatives 1..=r towards the data's own
        // (finite differences at the last sample). Without it a row can
        // end in a wild velocity or acceleration that the next row,
        // which must inherit it, cannot recover from.
        let (w, pull) = (design.w, design.pull);
        // This joint's right-hand side, grown to `n` terms.
        let grow_h =
            |design: &Design, y: &[f64], h_acc: &mut [f64; MAX_COEFS], have: &mut usize, n| {
                while *have < n {
                    let i = *have;
                    let hi = &mut h_acc[i];
                    *hi += dot4(&design.basis, i, |_, s| y[s]);
                    for (d, prow) in pull.iter().enumerate().take(r) {
                        *hi += prow[i] * (w * end_derivs[d]);
                    }
                    *have += 1;
                }
            };
        for n in (r + 1)..=nmax {
            if m + 1 < n && best.is_some() {
                // Under-determined and a block already passed: more terms
                // only add bits.
                break;
            }
            design.ensure_basis(r, n, nmax);
            design.grow(n, r);
            grow_h(design, &sc.y, &mut h_acc, &mut have, n);
            // `h_acc` holds at least `n` entries; the solve works on copies
            // and uses the first `n`.
            let mut g = design.g;
            let mut h = h_acc;
            for v in h.iter_mut().skip(n) {
                *v = 0.0;
            }
            if m < n || !cholesky_solve(&mut g, &mut h, n) {
                // Fewer samples than coefficients (a short row under C2), or
                // samples that cannot separate the terms: a small ridge picks
                // the smallest-norm fit. The error check below still decides.
                g = design.g;
                h = h_acc;
                for v in h.iter_mut().skip(n) {
                    *v = 0.0;
                }
                let scale = (0..n).map(|i| g[i][i]).fold(0.0, f64::max).max(1e-300);
                for (i, gi) in g.iter_mut().enumerate().take(n) {
                    gi[i] += 1e-9 * scale;
                }
                if !cholesky_solve(&mut g, &mut h, n) {
                    continue;
                }
            }
            // Fit error before quantisation: if it misses, no step can pass.
            if !fit_within(&design.basis, &sc.y, &h, n, self.tol) {
                continue;
            }
            let cand = quantise_and_check(
                &self.cfg,
                self.tol,
                self.atoms.as_ref(),
                (&h, n, false, wk, law, pred.as_ref()),
                (&design.tau, &q[lo..hi]),
                (&design.basis, &sc.y),
                (t0, dur, start),
            );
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
        if let Some(at) = self.atoms.filter(|a| usize::from(a.r) == r && plain) {
            // (Never with a prediction: `plain` excludes it.)
            // Atom blocks: the end-point terms plus the first `ma` atoms.
            let ka = usize::from(at.k).min(crate::stream::MAX_ATOMS);
            sc.abasis.clear();
            for &tau in &design.tau {
                let mut full = [0.0; MAX_COEFS];
                crate::poly::basis_values(r, tau, &mut full[..r + 1 + MAX_BUBBLES]);
                let mut row = [0.0; MAX_COEFS];
                row[..=r].copy_from_slice(&full[..=r]);
                for (m, a) in at.coef[..ka].iter().enumerate() {
                    row[r + 1 + m] = a.iter().zip(&full[r + 1..]).map(|(c, v)| c * v).sum();
                }
                sc.abasis.push(row);
            }
            for ma in 1..=ka {
                let n = r + 1 + ma;
                if m < n {
                    break;
                }
                let mut g = [[0.0; MAX_COEFS]; MAX_COEFS];
                let mut h = [0.0; MAX_COEFS];
                for (b, &y) in sc.abasis.iter().zip(&sc.y) {
                    for i in 0..n {
                        h[i] += b[i] * y;
                        for k in 0..=i {
                            g[i][k] += b[i] * b[k];
                        }
                    }
                }
                // The end pull acts on the end-point terms only: atoms, sums
                // of bubbles, have no end derivatives up to order r.
                for (d, prow) in pull.iter().enumerate().take(r) {
                    for i in 0..=r {
                        h[i] += prow[i] * (w * end_derivs[d]);
                        for k in 0..=i {
                            g[i][k] += prow[i] * prow[k];
                        }
                    }
                }
                if !cholesky_solve(&mut g, &mut h, n) {
                    continue;
                }
                if !fit_within(&sc.abasis, &sc.y, &h, n, self.tol) {
                    continue;
                }
                let cand = quantise_and_check(
                    &self.cfg,
                    self.tol,
                    Some(&at),
                    (&h, n, true, 0, None, None),
                    (&design.tau, &q[lo..hi]),
                    (&sc.abasis, &sc.y),
                    (t0, dur, start),
                );
                if let Some(c) = cand {
                    if best.is_none_or(|b| c.bits < b.bits) {
                        best = Some(c);
                    }
                }
            }
        }
        best
    }
}

/// Whether the unquantised fit `Σ h[i]·basis[s][i]` (first `n` terms) is
/// within `tol` of `y` at every sample.
fn fit_within(
    basis: &[[f64; MAX_COEFS]],
    y: &[f64],
    h: &[f64; MAX_COEFS],
    n: usize,
    tol: f64,
) -> bool {
    let h = &h[..n];
    basis.iter().zip(y).all(|(b, &y)| {
        let f: f64 = h.iter().zip(&b[..n]).map(|(c, v)| c * v).sum();
        crate::math::abs(f - y) <= tol
    })
}

/// The coarsest step at which the fitted coefficients `h[..n]` (bubble or
/// atom terms) still meet `tol` at every sample, as the joint rebuilds the
/// block, with the Golomb orders that make it shortest.
fn quantise_and_check(
    cfg: &StreamConfig,
    tol: f64,
    atoms: Option<&LearnedAtoms>,
    (h, n, use_atoms, warp, law, pred): (
        &[f64; MAX_COEFS],
        usize,
        bool,
        i8,
        Option<Law>,
        Option<&Segment>,
    ),
    (tau, q): (&[f64], &[f64]),
    (basis, y): (&[[f64; MAX_COEFS]], &[f64]),
    (t0, dur, start): (f64, f64, State),
) -> Option<Choice> {
    let r = cfg.cont.order();
    // Rounding bound of the pre-check below against the joint's own
    // arithmetic: far above a few ulp of every term involved.
    let qmax = q.iter().fold(0.0f64, |a, &v| a.max(crate::math::abs(v)));
    for s in 0..=MAX_STEP_EXP {
        let step = cfg.step(s);
        let mut blk = Block {
            n: n as u8,
            s,
            k: 0,
            kb: 0,
            z: [0; MAX_COEFS],
            atoms: use_atoms,
            // A predicted block's warp is its predictors'.
            warp: if pred.is_some() { 0 } else { warp },
            pred: pred.is_some(),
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
        let slack = 1e-12 * (1.0 + csum + qmax);
        let mut seg = block_segment(cfg, &blk, atoms, law.as_ref(), (t0, dur), start);
        if let Some(ps) = pred {
            add_prediction(&mut seg, ps);
        }
        let ok = basis
            .iter()
            .zip(y)
            .zip(tau.iter().zip(q))
            .all(|((b, &yk), (&tau, &qk))| {
                let f: f64 = c[..n].iter().zip(&b[..n]).map(|(c, v)| c * v).sum();
                let e = crate::math::abs(f - yk);
                e <= tol - slack
                    || (e <= tol + slack && crate::math::abs(seg.pos_tau(tau) - qk) <= tol)
            });
        if !ok {
            continue;
        }
        set_orders(&mut blk, r);
        return Some(Choice {
            block: blk,
            bits: blk.bit_len_in(cfg, law.is_some() || pred.is_some()) + u32::from(pred.is_some()),
            end: seg.end_state(),
            seg,
        });
    }
    None
}

/// Adds a prediction's coefficients to a residual block's segment, which
/// then runs on the prediction's warp or law (what
/// [`crate::stream::predict`] does at the joint, for one predictor sum).
fn add_prediction(seg: &mut Segment, ps: &Segment) {
    seg.warp = ps.warp;
    seg.law = ps.law;
    let n = ps.n.min(MAX_COEFS);
    for i in 0..n {
        seg.c[i] += ps.c[i];
    }
    seg.n = seg.n.max(n);
}

/// Sets a block's Golomb orders to those that code its coefficients in
/// the fewest bits.
fn set_orders(blk: &mut Block, r: usize) {
    let n = usize::from(blk.n);
    let group = |range: core::ops::Range<usize>, kmax: u8| {
        (0..=kmax)
            .map(|k| {
                let b: u32 = blk.z[range.clone()]
                    .iter()
                    .map(|&z| seg_len(z, u32::from(k)))
                    .sum();
                (k, b)
            })
            .min_by_key(|&(_, b)| b)
            .map_or(0, |(k, _)| k)
    };
    let k = group(0..(r + 1).min(n), 15);
    let kb = if n > r + 1 {
        group(r + 1..n, MAX_GOLOMB)
    } else {
        0
    };
    blk.k = k;
    blk.kb = kb;
}

fn validate(traj: &Trajectory, p: &EncoderParams) -> Result<StreamConfig, EncodeError> {
    if !(p.tol.is_finite() && p.tol > 0.0 && (1e-18..=1e18).contains(&p.tol)) {
        return Err(EncodeError::BadTolerance(p.tol));
    }
    if traj.joints() > MAX_JOINTS {
        return Err(EncodeError::TooManyJoints(traj.joints()));
    }
    if p.max_bubbles > MAX_BUBBLES {
        return Err(EncodeError::BadParameter("max_bubbles"));
    }
    if p.max_ticks == 0 || p.max_ticks > crate::stream::MAX_ROW_TICKS {
        return Err(EncodeError::BadParameter("max_ticks"));
    }
    if let Some(a) = &p.atoms {
        if usize::from(a.r) != p.continuity.order()
            || a.k == 0
            || usize::from(a.k) > crate::stream::MAX_ATOMS
        {
            return Err(EncodeError::BadParameter("atoms"));
        }
    }
    if !(1..=64).contains(&p.lookahead) {
        return Err(EncodeError::BadParameter("lookahead"));
    }
    if !(0.0..=1e3).contains(&p.end_pull_growth) {
        return Err(EncodeError::BadParameter("end_pull_growth"));
    }
    let dt = traj.mean_dt();
    let tick_us = crate::math::round(dt * 1e6);
    if !(1.0..=1e6).contains(&tick_us) {
        return Err(EncodeError::BadSampleInterval(dt));
    }
    // Q = 2^exp with tol/2 < Q ≤ tol.
    let mut exp: i32 = 0;
    while crate::stream::pow2(exp) > p.tol {
        exp -= 1;
    }
    while crate::stream::pow2(exp + 1) <= p.tol {
        exp += 1;
    }
    Ok(StreamConfig {
        joints: traj.joints() as u8,
        cont: p.continuity,
        exp: exp.clamp(-64, 63) as i8,
        tick_us: tick_us as u32,
        span_k: crate::stream::span_order(tick_us as u32),
        atoms: p.atoms.map(|a| a.tag),
        warps: p.warps && p.effort == Effort::Best,
        laws: p.laws && p.warps && p.effort == Effort::Best && p.continuity.order() <= 1,
        pred: if p.predict && p.spans == Spans::Shared {
            detect_predictors(traj, p.tol)
        } else {
            Predictors::default()
        },
    })
}

/// Joints whose samples are, to within a few tol over the whole
/// trajectory, a constant plus a ±1 sum of up to three earlier joints'
/// (each predictor moving): the predictors the stream declares. The
/// encoder still codes a block unpredicted wherever that is shorter.
fn detect_predictors(traj: &Trajectory, tol: f64) -> Predictors {
    let mut p = Predictors::default();
    let n = traj.joints().min(MAX_JOINTS);
    let range = |v: &mut dyn Iterator<Item = f64>| {
        let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
        hi - lo
    };
    let moving: Vec<bool> = (0..n)
        .map(|j| range(&mut traj.joint(j).iter().copied()) > PRED_MIN_RANGE * tol)
        .collect();
    for j in 1..n {
        if !moving[j] {
            continue;
        }
        let cands: Vec<usize> = (0..j).filter(|&m| moving[m]).collect();
        let mut best: Option<(f64, u8, u8)> = None;
        // Every assignment of −1, 0, +1 to the candidates with 1 ..= 3 nonzero.
        let combos = 3usize.pow(cands.len().min(7) as u32);
        for code in 1..combos {
            let (mut plus, mut minus, mut c, mut nz) = (0u8, 0u8, code, 0);
            for &m in &cands {
                match c % 3 {
                    1 => (plus, nz) = (plus | 1 << m, nz + 1),
                    2 => (minus, nz) = (minus | 1 << m, nz + 1),
                    _ => {}
                }
                c /= 3;
            }
            if nz > 3 {
                continue;
            }
            let w = |m: usize| {
                if plus & 1 << m != 0 {
                    1.0
                } else if minus & 1 << m != 0 {
                    -1.0
                } else {
                    0.0
                }
            };
            let mut resid = (0..traj.len()).map(|k| {
                traj.joint(j)[k] - cands.iter().map(|&m| w(m) * traj.joint(m)[k]).sum::<f64>()
            });
            let r = range(&mut resid);
            if r <= PRED_MAX_RESIDUAL * tol && best.is_none_or(|b| r < b.0) {
                best = Some((r, plus, minus));
            }
        }
        if let Some((_, plus, minus)) = best {
            p.plus[j] = plus;
            p.minus[j] = minus;
        }
    }
    p
}

/// A predicted joint moves over more than this many tol.
const PRED_MIN_RANGE: f64 = 100.0;
/// Largest range of a prediction's residual over the trajectory \[tol\].
const PRED_MAX_RESIDUAL: f64 = 4.0;

/// Encodes `traj` with the guarantee and search described in the module docs.
///
/// With [`Spans::Best`] (the default) the whole trajectory is encoded with
/// shared and with per-joint spans, each with and without time warps
/// ([`EncoderParams::warps`]), and the stream with fewer bits is kept: four
/// searches, and a fifth without time laws where the shared search with
/// warps took a law row ([`Effort::Fast`]: one). Measured, before warps, with `mdlg encode --json` on
/// `mdlg gen … --seed 1` (stream wire bits, shared / per joint): `ptp` at
/// 1e-4 rad 17,657 / 20,640, at 1e-5 25,799 / 25,294; `path` 18,675 /
/// 21,976 and 31,379 / 36,175; `demo` 25,253 / 22,926 and 43,000 / 38,729.
/// The greedy per-joint search lets an easy joint run one long high-degree
/// segment across a rest that shared knots would have cut; joints that move
/// independently (the `demo` class) gain from their own knots.
pub fn encode(traj: &Trajectory, p: &EncoderParams) -> Result<Encoded, EncodeError> {
    let run_with = |spans: Spans, warps: bool, laws: bool| -> Result<Encoded, EncodeError> {
        let mut enc = Session::new(
            traj,
            &EncoderParams {
                spans,
                warps,
                laws: laws && p.laws,
                ..*p
            },
        )?;
        while enc.step(traj.times(), traj.columns())? {}
        let mut e = enc.finish();
        // No row took a law: drop the per-row law flag (the rows are the
        // same; each is a bit shorter).
        if !e.rows.iter().any(|r| r.law.is_some()) {
            e.start.config.laws = false;
        }
        // No block was predicted: no predictors (and no prediction bits).
        if !e.rows.iter().any(|r| r.blocks.iter().any(|b| b.pred)) {
            e.start.config.pred = Predictors::default();
        }
        Ok(e)
    };
    let run = |spans: Spans, warps: bool| run_with(spans, warps, true);
    if p.effort == Effort::Fast {
        // The fast chain of rows can run into a state from which no row
        // passes (seen on sample times jittered by 9 % of the interval);
        // the full search, with its four variants, then encodes it.
        return run(p.spans, false).or_else(|_| {
            encode(
                traj,
                &EncoderParams {
                    effort: Effort::Best,
                    ..*p
                },
            )
        });
    }
    let spans: &[Spans] = match p.spans {
        Spans::Best => &[Spans::Shared, Spans::PerJoint],
        Spans::Shared => &[Spans::Shared],
        Spans::PerJoint => &[Spans::PerJoint],
    };
    // Warped blocks are chosen greedily, by their own bits; their end
    // states can make later segments dearer (up to 5 % more bits on some
    // generated files), so a stream without warps is encoded too.
    let warps: &[bool] = if p.warps { &[true, false] } else { &[false] };
    // Any search can fail where another passes (a chain of segments that
    // runs into a state no segment recovers from): keep the shortest that
    // passes.
    let mut best: Option<Encoded> = None;
    let mut err = None;
    for &sp in spans {
        for &w in warps {
            let first = run(sp, w);
            // Law rows are chosen greedily too (by bits per tick): where one
            // was taken, the same search without laws is run as well
            // (`mdlg gen ptp --seed 1` at 1e-4: 15 907 wire bits with the
            // laws it took, 15 814 without).
            let again = match &first {
                Ok(e) if e.rows.iter().any(|r| r.law.is_some()) => Some(run_with(sp, w, false)),
                _ => None,
            };
            for res in core::iter::once(first).chain(again) {
                match res {
                    Ok(e) => {
                        if best.as_ref().is_none_or(|b| e.bits() < b.bits()) {
                            best = Some(e);
                        }
                    }
                    Err(e) => err = err.or(Some(e)),
                }
            }
        }
    }
    match (best, err) {
        (Some(b), _) => Ok(b),
        (None, Some(e)) => Err(e),
        (None, None) => Err(EncodeError::BadParameter("spans")),
    }
}

/// The encoder's state between rows (shared by [`encode`] and [`OnlineEncoder`]).
struct Session {
    cfg: StreamConfig,
    p: EncoderParams,
    start: StartRecord,
    rows: Vec<Row>,
    state: [State; MAX_JOINTS],
    sched: Schedule,
    end_tick: u64,
    t0: f64,
    /// The previous row's span \[ticks\] (the fast search starts there).
    last_len: u64,
    /// The fast search's first direction from the previous span (longer?).
    up_first: core::cell::Cell<bool>,
    /// Fit buffers kept from row to row.
    pool: Pool,
    /// A law row planned to follow the row just emitted: (start tick, end
    /// tick, law).
    law_plan: Option<(u64, u64, Law)>,
    /// End ticks a law row was already tried for (each is tried once).
    law_tried: Vec<u64>,
}

/// Ticks at which the motion likely switches (a jump in acceleration: a
/// planner's phase change): local maxima of the summed third difference that
/// stand far above its median, and each neighbouring tick. Row lengths ending
/// there join the search's candidates.
fn kink_ticks(t: &[f64], q: &[&[f64]], t0: f64, tick: f64) -> Vec<u64> {
    let n = t.len();
    if n < 6 {
        return Vec::new();
    }
    let score: Vec<f64> = (1..n - 2)
        .map(|k| {
            q.iter()
                .map(|c| crate::math::abs(c[k + 2] - 3.0 * c[k + 1] + 3.0 * c[k] - c[k - 1]))
                .sum()
        })
        .collect();
    let mut sorted = score.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let mut out = Vec::new();
    for i in 0..score.len() {
        let lo = i.saturating_sub(2);
        let hi = (i + 3).min(score.len());
        let is_max = score[lo..hi].iter().all(|&s| s <= score[i]);
        if is_max && score[i] > 8.0 * median && score[i] > 0.0 {
            // score[i] spans samples i .. i+3; the switch lies near its middle.
            let tc = 0.5 * (t[i + 1] + t[i + 2]);
            let k = crate::math::round((tc - t0) / tick) as u64;
            for c in [k.saturating_sub(1), k, k + 1] {
                if c > 0 {
                    out.push(c);
                }
            }
        }
    }
    out.sort_unstable();
    out.dedup();
    out
}

impl Session {
    fn new(traj: &Trajectory, p: &EncoderParams) -> Result<Self, EncodeError> {
        let cfg = validate(traj, p)?;
        let q = cfg.unit();
        let mut p0 = [0i64; MAX_JOINTS];
        let mut state = [State::default(); MAX_JOINTS];
        for j in 0..traj.joints() {
            let z = crate::math::round(traj.joint(j)[0] / q);
            if crate::math::abs(z) > crate::stream::MAX_COEF_MAGNITUDE as f64 {
                return Err(EncodeError::PositionRange { joint: j });
            }
            p0[j] = z as i64;
            state[j].p = z * q;
        }
        let t0 = traj.times()[0];
        let end_tick = Self::end_tick(traj, &cfg);
        Ok(Self {
            cfg,
            p: *p,
            start: StartRecord { config: cfg, p0 },
            rows: Vec::new(),
            state,
            sched: Schedule::new(cfg.joints),
            end_tick,
            t0,
            last_len: 1,
            up_first: core::cell::Cell::new(true),
            pool: Pool::default(),
            law_plan: None,
            law_tried: Vec::new(),
        })
    }

    /// The last knot: the first tick not before the last sample.
    fn end_tick(traj: &Trajectory, cfg: &StreamConfig) -> u64 {
        let (t0, tl) = (traj.times()[0], traj.times()[traj.len() - 1]);
        let e = crate::math::round((tl - t0) / cfg.tick()).max(1.0) as u64;
        if t0 + e as f64 * cfg.tick() < tl {
            e + 1
        } else {
            e
        }
    }

    fn knot(&self, tick: u64) -> f64 {
        self.t0 + tick as f64 * self.cfg.tick()
    }

    /// The samples a row from `tick` of span `len` covers (`lo..hi`, late
    /// samples included: see [`Self::late`]) and its start and end \[s\].
    fn row_samples(&self, t: &[f64], tick: u64, len: u64) -> (usize, usize, f64, f64) {
        let ka = self.knot(tick);
        let lo = t.partition_point(|&x| x < ka - 1e-9);
        let kb = self.knot(tick + len);
        let hi = t.partition_point(|&x| x <= kb + self.late());
        (lo, hi, ka, kb)
    }

    /// How far past its end a segment is also checked \[s\]: samples that
    /// late belong to both it and the next segment. The next segment starts
    /// with this one's end state and can barely move a sample that close to
    /// its start (by τ² times its coefficients), so it must already be
    /// within tol there: on jittered sampling a sample 9 µs after a knot
    /// otherwise makes the next segment unencodable.
    fn late(&self) -> f64 {
        LATE * self.cfg.tick()
    }

    /// The tick the next row starts at.
    fn tick(&self) -> u64 {
        self.sched.start()
    }

    /// Emits the next row from the samples `(t, q)` (`q[j][k]`): a segment
    /// for each joint whose segment ends earliest. The caller guarantees
    /// that samples reach at least `max_ticks` beyond the row's start, or
    /// the end of the trajectory. Returns false when the stream is complete.
    fn step(&mut self, t: &[f64], q: &[Vec<f64>]) -> Result<bool, EncodeError> {
        let pool = core::mem::take(&mut self.pool);
        let mut fitter = Fitter::new(self.cfg, &self.p, t, pool);
        let res = self.step_with(&mut fitter, t, q);
        self.pool = fitter.into_pool();
        res
    }

    fn step_with(
        &mut self,
        fitter: &mut Fitter<'_>,
        t: &[f64],
        q: &[Vec<f64>],
    ) -> Result<bool, EncodeError> {
        let tick = self.tick();
        if tick >= self.end_tick {
            return Ok(false);
        }
        let ka = self.knot(tick);
        let lo = t.partition_point(|&x| x < ka - 1e-9);
        let max_len = (self.end_tick - tick).min(u64::from(self.p.max_ticks));
        // Candidate lengths: geometric (×1.15), plus every length that ends
        // on a likely switch point of the joint.
        let mut geo: Vec<u64> = Vec::new();
        let mut len = 1u64;
        loop {
            geo.push(len);
            if len >= max_len {
                break;
            }
            len = (len + 1).max((len as f64 * 1.15) as u64).min(max_len);
        }
        // Switch points within this row's look-ahead window only, so that
        // the online encoder (which sees no further) finds the same ones.
        let win_hi = t.partition_point(|&x| x <= self.knot(tick + max_len) + self.late());
        fitter.window_hi = win_hi;
        if self.p.effort == Effort::Fast {
            let (row, ends) = self.fast_row(fitter, (t, q), max_len)?;
            self.last_len = u64::from(
                row.ticks[member_iter(row.members, self.cfg.joints)
                    .next()
                    .unwrap_or(0)],
            );
            self.rows.push(row);
            self.state = ends;
            self.sched.advance(&row);
            return Ok(true);
        }
        let members = self.sched.members();
        if let Some((at, end, law)) = self.law_plan.take() {
            if at == tick {
                if let Some((_, row, ends)) =
                    self.try_law_row(fitter, (t, q), (tick, &self.state), end - tick, law)
                {
                    self.rows.push(row);
                    self.state = ends;
                    self.sched.advance(&row);
                    return Ok(true);
                }
            }
        }
        let mut row = Row {
            members,
            ..Row::default()
        };
        let mut ends = self.state;
        let mut cands: Vec<u64> = Vec::new();
        let all: Vec<&[f64]> = q.iter().map(|c| &c[lo..win_hi]).collect();
        let shared_kinks: Vec<u64> = kink_ticks(&t[lo..win_hi], &all, self.t0, self.cfg.tick())
            .into_iter()
            .filter(|&k| k > tick && k - tick <= max_len)
            .map(|k| k - tick)
            .collect();
        if self.p.spans != Spans::PerJoint {
            cands.extend_from_slice(&geo);
            cands.extend_from_slice(&shared_kinks);
            cands.sort_unstable();
            cands.dedup();
            let mut best: Option<(f64, Row, [State; MAX_JOINTS])> = None;
            let mut fails = 0;
            for &len in &cands {
                if let Some((bits, cand, e)) = self.try_row(fitter, (t, q), len) {
                    fails = 0;
                    let rate = f64::from(bits) / len as f64;
                    if best.as_ref().is_none_or(|b| rate <= b.0) {
                        best = Some((rate, cand, e));
                    }
                } else {
                    fails += 1;
                    if fails >= 3 {
                        break;
                    }
                }
            }
            let Some((rate, r, e)) = best else {
                return Err(self.unencodable(fitter, (t, q)));
            };
            let best_len =
                u64::from(r.ticks[member_iter(r.members, self.cfg.joints).next().unwrap_or(0)]);
            row = r;
            ends = e;
            if let Some((lrate, lrow, lends, plan)) =
                self.law_candidate(fitter, (t, q), max_len, win_hi, &shared_kinks, best_len)
            {
                if lrate < rate {
                    row = lrow;
                    ends = lends;
                    self.law_plan = plan;
                }
            }
        }
        // Per joint. A row must fit `PLAIN_ROW_BITS`: each member leaves room
        // for the ones after it, more room on a retry.
        let mut reserve = 48u32;
        let n_members = member_iter(members, self.cfg.joints).count() as u32;
        if self.p.spans == Spans::PerJoint {
            loop {
                match self.joint_segments(
                    fitter,
                    &geo,
                    &shared_kinks,
                    reserve,
                    (t, q),
                    &mut row,
                    &mut ends,
                ) {
                    Ok(()) => break,
                    // No room left to give: the failing joint cannot be
                    // encoded even alone in the row.
                    Err(e) if n_members <= 1 || reserve * (n_members - 1) >= PLAIN_ROW_BITS => {
                        return Err(e)
                    }
                    Err(_) => reserve *= 2,
                }
            }
        }
        self.rows.push(row);
        self.state = ends;
        self.sched.advance(&row);
        Ok(true)
    }

    /// The row of span `len` \[ticks\] in which every member joint takes its
    /// cheapest passing block, with its bits and the joints' end states;
    /// `None` if a joint has no passing block or the row exceeds
    /// [`PLAIN_ROW_BITS`].
    fn try_row(
        &self,
        fitter: &mut Fitter<'_>,
        (t, q): (&[f64], &[Vec<f64>]),
        len: u64,
    ) -> Option<(u32, Row, [State; MAX_JOINTS])> {
        let tick = self.tick();
        let (lo, hi, ka, kb) = self.row_samples(t, tick, len);
        let mut row = Row {
            members: self.sched.members(),
            ..Row::default()
        };
        let mut ends = self.state;
        let mut segs = [Segment::hold(ka, kb - ka, State::default(), self.cfg.cont); MAX_JOINTS];
        for j in member_iter(row.members, self.cfg.joints) {
            row.ticks[j] = len as u32;
            let plain = fitter.best_block(&q[j], lo, hi, ka, kb - ka, self.state[j]);
            let c = self.with_prediction(
                fitter,
                (&row, &segs, j),
                plain,
                (&q[j], lo, hi),
                (ka, kb - ka, self.state[j]),
            )?;
            row.blocks[j] = c.block;
            ends[j] = c.end;
            segs[j] = c.seg;
        }
        // A row must fit one frame.
        let bits = row.bit_len(&self.cfg);
        (bits <= PLAIN_ROW_BITS).then_some((bits, row, ends))
    }

    /// Member `j`'s block in `row` (the members before `j` chosen, their
    /// segments in `segs`): `plain`, or where `j` is predictable
    /// ([`Row::predictable`]) the cheaper of `plain` plus its prediction
    /// bit and a residual on the prediction.
    fn with_prediction(
        &self,
        fitter: &mut Fitter<'_>,
        (row, segs, j): (&Row, &[Segment; MAX_JOINTS], usize),
        plain: Option<Choice>,
        (qj, lo, hi): (&[f64], usize, usize),
        (ka, dur, start): (f64, f64, State),
    ) -> Option<Choice> {
        if !row.predictable(&self.cfg, j) {
            return plain;
        }
        let mut base = Segment::hold(ka, dur, start, self.cfg.cont);
        predict(&mut base, &self.cfg.pred, j, segs);
        let first = member_iter(self.cfg.pred.of(j), self.cfg.joints).next()?;
        let wk = if row.law.is_some() {
            0
        } else {
            row.blocks[first].warp
        };
        fitter.pred = Some(base);
        let residual = fitter.best_block_warped(qj, lo, hi, ka, dur, start, wk, row.law);
        fitter.pred = None;
        let plain = plain.map(|mut c| {
            c.bits += 1;
            c
        });
        match (plain, residual) {
            (Some(p), Some(r)) => Some(if r.bits < p.bits { r } else { p }),
            (p, r) => p.or(r),
        }
    }

    /// The row from `tick` (joint states `states`) of span `len` \[ticks\]
    /// in which every member's block runs on `law` (or holds), with its
    /// bits and end states; `None` if a joint has no passing block, no
    /// joint moves, or the row is too long.
    fn try_law_row(
        &self,
        fitter: &mut Fitter<'_>,
        (t, q): (&[f64], &[Vec<f64>]),
        (tick, states): (u64, &[State; MAX_JOINTS]),
        len: u64,
        law: Law,
    ) -> Option<(u32, Row, [State; MAX_JOINTS])> {
        let (lo, hi, ka, kb) = self.row_samples(t, tick, len);
        let dur = kb - ka;
        let mut row = Row {
            members: self.sched.members(),
            law: Some(law),
            ..Row::default()
        };
        let mut ends = *states;
        let mut moving = false;
        let mut segs = [Segment::hold(ka, dur, State::default(), self.cfg.cont); MAX_JOINTS];
        for j in member_iter(row.members, self.cfg.joints) {
            row.ticks[j] = len as u32;
            let hold = Segment::hold(ka, dur, states[j], self.cfg.cont);
            let holds = (lo..hi)
                .all(|i| crate::math::abs(hold.pos_tau((t[i] - ka) / dur) - q[j][i]) <= self.p.tol);
            let plain = if holds {
                Some(Choice {
                    block: Block::default(),
                    bits: 1,
                    end: hold.end_state(),
                    seg: hold,
                })
            } else {
                fitter.best_block_warped(&q[j], lo, hi, ka, dur, states[j], 0, Some(law))
            };
            let c = self.with_prediction(
                fitter,
                (&row, &segs, j),
                plain,
                (&q[j], lo, hi),
                (ka, dur, states[j]),
            )?;
            row.blocks[j] = c.block;
            ends[j] = c.end;
            segs[j] = c.seg;
            moving |= c.block.n > 0 || c.block.pred;
        }
        let bits = row.bit_len(&self.cfg);
        (moving && bits <= crate::stream::MAX_ROW_BITS).then_some((bits, row, ends))
    }

    /// A plain row of span `len` from the current tick whose members end
    /// in the states `target` (as nearly as quantisation allows: end-point
    /// terms only), if every sample stays within tol.
    fn lead_in_row(
        &self,
        (t, q): (&[f64], &[Vec<f64>]),
        len: u64,
        target: &[State; MAX_JOINTS],
        vtol: f64,
    ) -> Option<(u32, Row, [State; MAX_JOINTS])> {
        let tick = self.tick();
        let (lo, hi, ka, kb) = self.row_samples(t, tick, len);
        let dur = kb - ka;
        let r = self.cfg.cont.order();
        let mut row = Row {
            members: self.sched.members(),
            ..Row::default()
        };
        let mut ends = self.state;
        let within = |seg: &Segment, j: usize| {
            (lo..hi)
                .all(|i| crate::math::abs(seg.pos_tau((t[i] - ka) / dur) - q[j][i]) <= self.p.tol)
        };
        let mut segs = [Segment::hold(ka, dur, State::default(), self.cfg.cont); MAX_JOINTS];
        for j in member_iter(row.members, self.cfg.joints) {
            row.ticks[j] = len as u32;
            // Plain, and where the joint is predictable a residual on its
            // prediction: whichever is shorter.
            let mut base = Segment::hold(ka, dur, self.state[j], self.cfg.cont);
            let pred = row.predictable(&self.cfg, j).then(|| {
                predict(&mut base, &self.cfg.pred, j, &segs);
                base
            });
            let mut found: Option<(Block, Segment, u32)> = None;
            for p in core::iter::once(None).chain(pred.map(Some)) {
                let seg_of = |b: &Block| {
                    let mut seg = block_segment(&self.cfg, b, None, None, (ka, dur), self.state[j]);
                    if let Some(ps) = &p {
                        add_prediction(&mut seg, ps);
                    }
                    seg
                };
                let hold = seg_of(&Block::default());
                let (hp, hdq, _) = hold.eval_tau(1.0);
                // H₀(1) = 1, H₁'(1) = 27/4, every other end value 0.
                let c = [target[j].p - hp, (target[j].v * dur - hdq) / 6.75];
                let ne = (r + 1).min(2);
                let taus: Vec<f64> = (lo..hi).map(|i| (t[i] - ka) / dur).collect();
                for s in 0..=MAX_STEP_EXP {
                    let step = self.cfg.step(s);
                    let mut blk = Block {
                        n: ne as u8,
                        s,
                        pred: p.is_some(),
                        ..Block::default()
                    };
                    for (z, &v) in blk.z.iter_mut().zip(&c).take(ne) {
                        let x = crate::math::round(v / step);
                        if crate::math::abs(x) > crate::stream::MAX_COEF_MAGNITUDE as f64 {
                            return None;
                        }
                        *z = x as i64;
                    }
                    // Coarser steps end farther from the target.
                    let base = seg_of(&blk);
                    let e = base.end_state();
                    // A predicted joint's state follows its predictors' (and
                    // so does its prediction in the law row): no target.
                    let ends_near = p.is_some()
                        || crate::math::abs(e.p - target[j].p) <= 0.25 * self.p.tol
                            && (r == 0 || crate::math::abs(e.v - target[j].v) <= vtol);
                    if !ends_near {
                        continue;
                    }
                    // Bubbles (which leave the end state alone) for the
                    // samples in between, fewest first.
                    let y: Vec<f64> = (lo..hi)
                        .zip(&taus)
                        .map(|(i, &tk)| q[j][i] - base.pos_tau(tk))
                        .collect();
                    for nb in 0..=LEAD_IN_BUBBLES.min(self.p.max_bubbles) {
                        let mut b = blk;
                        if nb > 0 {
                            let n = ne + nb;
                            let mut g = [[0.0; MAX_COEFS]; MAX_COEFS];
                            let mut h = [0.0; MAX_COEFS];
                            for (&tk, &yk) in taus.iter().zip(&y) {
                                let mut v = [0.0; MAX_COEFS];
                                crate::poly::basis_values(r, tk, &mut v[..n]);
                                for a in ne..n {
                                    h[a - ne] += v[a] * yk;
                                    for cc in ne..=a {
                                        g[a - ne][cc - ne] += v[a] * v[cc];
                                    }
                                }
                            }
                            if taus.len() < nb || !cholesky_solve(&mut g, &mut h, nb) {
                                break;
                            }
                            b.n = n as u8;
                            for (z, &v) in b.z[ne..n].iter_mut().zip(&h[..nb]) {
                                *z = crate::math::round(v / step) as i64;
                            }
                        }
                        if b.z[..usize::from(b.n)].iter().all(|&z| z == 0) {
                            b = Block {
                                pred: p.is_some(),
                                ..Block::default()
                            };
                        }
                        set_orders(&mut b, r);
                        let seg = seg_of(&b);
                        if within(&seg, j) {
                            let bits = b.bit_len_in(&self.cfg, p.is_some());
                            if found.as_ref().is_none_or(|f| bits < f.2) {
                                found = Some((b, seg, bits));
                            }
                            break;
                        }
                    }
                }
            }
            let (blk, seg, _) = found?;
            row.blocks[j] = blk;
            ends[j] = seg.end_state();
            segs[j] = seg;
        }
        let bits = row.bit_len(&self.cfg);
        (bits <= PLAIN_ROW_BITS).then_some((bits, row, ends))
    }

    /// The law row, or a short plain row and the law row after it (found
    /// by [`crate::lawfit`]), that covers the most ticks at the fewest bits
    /// per tick from the current tick to the end of the trajectory or of a
    /// move (where every joint comes to rest), if any passes: its rate,
    /// the row to emit now, its end states, and the law row planned next.
    #[allow(clippy::type_complexity)]
    fn law_candidate(
        &mut self,
        fitter: &mut Fitter<'_>,
        (t, q): (&[f64], &[Vec<f64>]),
        max_len: u64,
        win_hi: usize,
        kinks: &[u64],
        best_len: u64,
    ) -> Option<(f64, Row, [State; MAX_JOINTS], Option<(u64, u64, Law)>)> {
        let tick = self.tick();
        let all = (1u16 << self.cfg.joints) - 1;
        if !self.cfg.laws || u16::from(self.sched.members()) != all {
            return None;
        }
        // Ends: the trajectory's (if in reach) and every switch after which
        // all joints rest for a few samples.
        let mut ends: Vec<u64> = Vec::new();
        if self.end_tick - tick <= max_len {
            ends.push(self.end_tick);
        }
        for &k in kinks {
            let i = t.partition_point(|&x| x < self.knot(tick + k) - 1e-9);
            let rest = i + 4 <= win_hi
                && q.iter().all(|c| {
                    c[i..i + 4]
                        .iter()
                        .all(|&v| crate::math::abs(v - c[i]) <= 0.5 * self.p.tol)
                });
            if rest {
                ends.push(tick + k);
            }
        }
        // A law row must replace several plain rows to pay for its law.
        let min_len = MIN_LAW_TICKS.max(LAW_MIN_ROWS * best_len);
        ends.retain(|&e| e >= tick + min_len && !self.law_tried.contains(&e));
        ends.sort_unstable();
        ends.dedup();
        // A cluster of neighbouring ends (a switch's ticks, a rest's first
        // samples) is one move's end: its first.
        let mut last = None;
        ends.retain(|&e| {
            let keep = last.is_none_or(|l| e > l + LAW_END_GAP);
            last = Some(e);
            keep
        });
        let r = self.cfg.cont.order();
        let mut best: Option<(f64, Row, [State; MAX_JOINTS], Option<(u64, u64, Law)>)> = None;
        for &e in &ends {
            self.law_tried.push(e);
            // The free-start laws of neighbouring lead-ins are alike: each
            // starts from the last.
            let mut prev_law = None;
            for k in LAW_LEAD_INS {
                if tick + k + MIN_LAW_TICKS > e {
                    break;
                }
                let at = tick + k;
                let (ka, kb) = (self.knot(at), self.knot(e));
                let lo = t.partition_point(|&x| x < ka - 1e-9);
                let hi = t.partition_point(|&x| x <= kb + self.late());
                let from_rest = k == 0
                    && member_iter(self.sched.members(), self.cfg.joints)
                        .all(|j| crate::math::abs(self.state[j].v) <= 1e-9);
                let problem = crate::lawfit::LawProblem {
                    r,
                    t: &t[lo..hi],
                    joints: member_iter(self.sched.members(), self.cfg.joints)
                        .map(|j| (&q[j][lo..hi], self.state[j]))
                        .collect(),
                    t0: ka,
                    dur: kb - ka,
                    free_start: k > 0,
                };
                // Switches inside the row, one per cluster: a trapezoidal
                // move has at most two (and its ends); more, and it is not
                // one move.
                let mut hints: Vec<f64> = Vec::new();
                let mut last = None;
                for &kk in kinks.iter().filter(|&&kk| tick + kk > at && tick + kk < e) {
                    if last.is_none_or(|l| kk > l + LAW_END_GAP) {
                        hints.push((tick + kk - at) as f64 / (e - at) as f64);
                    }
                    last = Some(kk);
                }
                if hints.len() > LAW_MAX_SWITCHES {
                    break;
                }
                let Some((law, rms)) = problem.solve(from_rest, prev_law, &hints) else {
                    continue;
                };
                if k > 0 {
                    prev_law = Some(law);
                }
                // The trial fits already miss: no block of this law passes;
                // far off, no other lead-in will either (a move that is not
                // trapezoidal).
                if rms > self.p.tol {
                    if k > 0 && rms > LAW_GIVE_UP * self.p.tol {
                        break;
                    }
                    continue;
                }
                // A short row first: into the start state the law's fit asks for.
                let (pre_bits, pre, start) = if k == 0 {
                    (0, None, self.state)
                } else {
                    let Some(st) = problem.start_states(&law) else {
                        continue;
                    };
                    let mut target = self.state;
                    for (j, s) in member_iter(self.sched.members(), self.cfg.joints).zip(st) {
                        target[j] = s;
                    }
                    // The law row's start slope in u is v·T/u'(0): a
                    // velocity error that its bubbles can absorb.
                    let vtol = LEAD_IN_SLOPE_TOL * self.p.tol * law.at(0.0).1 / (kb - ka);
                    let Some((b, row, st)) = self.lead_in_row((t, q), k, &target, vtol) else {
                        continue;
                    };
                    (b, Some(row), st)
                };

                let Some((bits, row, ends)) =
                    self.try_law_row(fitter, (t, q), (at, &start), e - at, law)
                else {
                    continue;
                };
                let rate = f64::from(pre_bits + bits) / (e - tick) as f64;
                if best.as_ref().is_none_or(|b| rate < b.0) {
                    best = Some(match pre {
                        None => (rate, row, ends, None),
                        Some(p) => (rate, p, start, Some((at, e, law))),
                    });
                }
            }
        }
        best
    }

    /// The error when not even a one-tick row passes: the first member
    /// joint without a passing block (never emit a row that misses tol).
    fn unencodable(&self, fitter: &mut Fitter<'_>, (t, q): (&[f64], &[Vec<f64>])) -> EncodeError {
        let tick = self.tick();
        let ka = self.knot(tick);
        let lo = t.partition_point(|&x| x < ka - 1e-9);
        let kb = self.knot(tick + 1);
        let hi = t.partition_point(|&x| x <= kb + self.late());
        let joint = member_iter(self.sched.members(), self.cfg.joints)
            .find(|&j| {
                fitter
                    .best_block(&q[j], lo, hi, ka, kb - ka, self.state[j])
                    .is_none()
            })
            .unwrap_or(0);
        EncodeError::Unencodable { joint, tick }
    }

    /// [`Effort::Fast`]: shared spans; a local search for the fewest bits
    /// per tick from the previous row's span (rows tend to be alike): halve
    /// until a row passes, then step 25 % longer while the rate falls, or
    /// else 20 % shorter while it falls. Three to five row fits instead of
    /// the full search's sixty-odd, and no switch-point scan.
    fn fast_row(
        &self,
        fitter: &mut Fitter<'_>,
        (t, q): (&[f64], &[Vec<f64>]),
        max_len: u64,
    ) -> Result<(Row, [State; MAX_JOINTS]), EncodeError> {
        let mut best: Option<(f64, Row, [State; MAX_JOINTS])> = None;
        let guess = self.last_len.clamp(1, max_len);
        // Bits per tick of the row of span `len` (None: no such row).
        let mut rate = |fitter: &mut Fitter<'_>, len: u64| -> Option<f64> {
            let (bits, row, ends) = self.try_row(fitter, (t, q), len)?;
            let r = f64::from(bits) / len as f64;
            if best.as_ref().is_none_or(|b| r <= b.0) {
                best = Some((r, row, ends));
            }
            Some(r)
        };
        let up = |len: u64| (len + len.div_ceil(4)).min(max_len);
        // Strictly shorter (a fifth rounds to 0 below 5 ticks).
        let down = |len: u64| len - (len / 5).max(1);
        // A passing span near the guess: halve from a failing guess.
        let (mut at, mut r_at) = (guess, rate(fitter, guess));
        let mut fail_above = None;
        while r_at.is_none() && at > 1 {
            fail_above = Some(at);
            at /= 2;
            r_at = rate(fitter, at);
        }
        let Some(mut r_at) = r_at else {
            return Err(self.unencodable(fitter, (t, q)));
        };
        // Walk in the direction that paid last time, in 25 % / 20 % steps
        // while the rate falls; a walk that does not move turns the next
        // row's first direction round.
        let up_first = self.up_first.get();
        let mut moved = false;
        if up_first {
            while at < max_len && fail_above.is_none_or(|f| up(at) < f) {
                match rate(fitter, up(at)) {
                    Some(r) if r < r_at => (at, r_at, moved) = (up(at), r, true),
                    _ => break,
                }
            }
        } else {
            while at > 1 {
                match rate(fitter, down(at)) {
                    Some(r) if r < r_at => (at, r_at, moved) = (down(at), r, true),
                    _ => break,
                }
            }
        }
        if !moved {
            self.up_first.set(!up_first);
        }
        match best {
            Some((_, row, ends)) => Ok((row, ends)),
            None => Err(self.unencodable(fitter, (t, q))),
        }
    }

    /// Chooses each member joint's span and block in turn (per-joint spans).
    #[allow(clippy::too_many_arguments)]
    fn joint_segments(
        &self,
        fitter: &mut Fitter<'_>,
        geo: &[u64],
        shared_kinks: &[u64],
        reserve: u32,
        (t, q): (&[f64], &[Vec<f64>]),
        row: &mut Row,
        ends: &mut [State; MAX_JOINTS],
    ) -> Result<(), EncodeError> {
        let tick = self.tick();
        let ka = self.knot(tick);
        let lo = t.partition_point(|&x| x < ka - 1e-9);
        let max_len = (self.end_tick - tick).min(u64::from(self.p.max_ticks));
        let win_hi = fitter.window_hi;
        let members = row.members;
        let mut left = member_iter(members, self.cfg.joints).count() as u32;
        let mut prev_span: Option<u32> = None;
        let mut row_bits = 0u32;
        let mut cands: Vec<u64> = Vec::new();
        for j in member_iter(members, self.cfg.joints) {
            cands.clear();
            cands.extend_from_slice(geo);
            cands.extend_from_slice(shared_kinks);
            let col = [&q[j][lo..win_hi]];
            for k in kink_ticks(&t[lo..win_hi], &col, self.t0, self.cfg.tick()) {
                if k > tick && k - tick <= max_len {
                    cands.push(k - tick);
                }
            }
            // The previous member's span costs one bit.
            if let Some(p) = prev_span {
                cands.push(u64::from(p));
            }
            cands.sort_unstable();
            cands.dedup();
            left -= 1;
            let budget = PLAIN_ROW_BITS.saturating_sub(reserve * left);
            let mut passing: Vec<(f64, u32, u32, Choice)> = Vec::new();
            let mut fails = 0;
            for &len in &cands {
                let kb = self.knot(tick + len);
                let hi = t.partition_point(|&x| x <= kb + self.late());
                let c = fitter.best_block(&q[j], lo, hi, ka, kb - ka, self.state[j]);
                // A row must fit one frame.
                match c.map(|c| (c, c.bits + span_len(&self.cfg, len as u32, prev_span))) {
                    Some((c, bits)) if row_bits + bits <= budget => {
                        fails = 0;
                        passing.push((f64::from(bits) / len as f64, len as u32, bits, c));
                    }
                    _ => {
                        fails += 1;
                        if fails >= 3 {
                            break;
                        }
                    }
                }
            }
            // Lowest rate first; among equal rates the longest.
            passing.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)));
            let la = self.p.lookahead;
            let best = if la > 1 && passing.len() > 1 {
                // The few cheapest by rate, judged with the best segment
                // that would follow each (within this row's window).
                let mut pick = None;
                let mut best_rate = f64::INFINITY;
                for cand in passing.iter().take(la) {
                    let (_, len, bits, c) = *cand;
                    let next = self.solo_rate(
                        fitter,
                        j,
                        tick + u64::from(len),
                        tick + max_len,
                        c.end,
                        (t, q),
                    );
                    let rate = match next {
                        Some((b2, l2)) => f64::from(bits + b2) / f64::from(len + l2),
                        None => f64::from(bits) / f64::from(len),
                    };
                    if rate < best_rate {
                        best_rate = rate;
                        pick = Some(*cand);
                    }
                }
                pick
            } else {
                passing.first().copied()
            };
            // Not even a one-tick segment passes: say so (never emit a row
            // that misses tol).
            let Some((_, len, bits, c)) = best else {
                return Err(EncodeError::Unencodable { joint: j, tick });
            };
            row.ticks[j] = len;
            row.blocks[j] = c.block;
            ends[j] = c.end;
            row_bits += bits;
            prev_span = Some(len);
        }
        Ok(())
    }

    /// The cheapest-rate segment (bits, ticks) of joint `j` from `from` with
    /// state `st`, ending no later than `limit` (no samples beyond it are used).
    fn solo_rate(
        &self,
        fitter: &mut Fitter<'_>,
        j: usize,
        from: u64,
        limit: u64,
        st: State,
        (t, q): (&[f64], &[Vec<f64>]),
    ) -> Option<(u32, u32)> {
        if from >= limit {
            return None;
        }
        let ka = self.knot(from);
        let lo = t.partition_point(|&x| x < ka - 1e-9);
        let max_len = limit - from;
        // The follower's rate is an estimate: unwarped blocks only.
        fitter.try_warps = false;
        let mut best: Option<(f64, u32, u32)> = None;
        let mut len = 1u64;
        let mut fails = 0;
        loop {
            let kb = self.knot(from + len);
            let hi = t.partition_point(|&x| x <= kb + self.late());
            match fitter.best_block(&q[j], lo, hi, ka, kb - ka, st) {
                Some(c) => {
                    fails = 0;
                    let bits = c.bits + span_len(&self.cfg, len as u32, None);
                    let rate = f64::from(bits) / len as f64;
                    if best.is_none_or(|b| rate <= b.0) {
                        best = Some((rate, bits, len as u32));
                    }
                }
                None => {
                    fails += 1;
                    if fails >= 3 {
                        break;
                    }
                }
            }
            if len >= max_len {
                break;
            }
            len = (len + 1).max((len as f64 * 1.15) as u64).min(max_len);
        }
        fitter.try_warps = true;
        best.map(|(_, b, l)| (b, l))
    }

    fn finish(self) -> Encoded {
        Encoded {
            start: self.start,
            rows: self.rows,
            t0: self.t0,
            atoms: self.p.atoms,
        }
    }
}

/// Encodes samples as they arrive. Each [`OnlineEncoder::push`] may emit
/// rows; a row is emitted once `max_ticks` ticks of input beyond its start
/// are available (the bounded delay), and [`OnlineEncoder::finish`] flushes.
/// The rows equal those of [`encode`] on the whole trajectory.
pub struct OnlineEncoder {
    times: Vec<f64>,
    q: Vec<Vec<f64>>,
    p: EncoderParams,
    session: Option<Session>,
    emitted: usize,
}

impl OnlineEncoder {
    /// An encoder for `joints` joints.
    pub fn new(joints: usize, p: EncoderParams) -> Self {
        Self {
            times: Vec::new(),
            q: alloc::vec![Vec::new(); joints],
            // Predictors are found from the whole trajectory, which an
            // online encoder never has.
            p: EncoderParams {
                predict: false,
                ..p
            },
            session: None,
            emitted: 0,
        }
    }

    /// Rows emitted so far and not yet taken.
    fn drain(&mut self, out: &mut Vec<Row>) {
        if let Some(s) = &self.session {
            out.extend_from_slice(&s.rows[self.emitted..]);
            self.emitted = s.rows.len();
        }
    }

    /// Adds one sample (time \[s\], one position per joint \[rad\]) and appends any
    /// rows that are now final to `out`. The stream's tick is the first two
    /// intervals' mean (rounded to 1 µs), so on uniformly sampled input the
    /// rows equal those of [`encode`].
    pub fn push(&mut self, t: f64, q: &[f64], out: &mut Vec<Row>) -> Result<(), EncodeError> {
        if q.len() != self.q.len() || !t.is_finite() || q.iter().any(|v| !v.is_finite()) {
            return Err(EncodeError::BadParameter("sample"));
        }
        if self.times.last().is_some_and(|&l| t <= l) {
            return Err(EncodeError::BadParameter("sample time"));
        }
        self.times.push(t);
        for (col, &v) in self.q.iter_mut().zip(q) {
            col.push(v);
        }
        if self.times.len() < 3 {
            return Ok(());
        }
        if self.session.is_none() {
            let head = Trajectory::new(self.times.clone(), self.q.clone())
                .map_err(|_| EncodeError::BadParameter("sample"))?;
            let mut s = Session::new(&head, &self.p)?;
            s.end_tick = u64::MAX; // unknown until finish
            self.session = Some(s);
        }
        let s = self.session.as_mut().expect("session exists");
        // A row is final once max_ticks of input lie beyond its start.
        let mut res = Ok(());
        while t + 1e-9 >= s.knot(s.tick() + u64::from(self.p.max_ticks)) + s.late() {
            match s.step(&self.times, &self.q) {
                Ok(true) => {}
                Ok(false) => break,
                Err(e) => {
                    res = Err(e);
                    break;
                }
            }
        }
        // Rows finished before an error are still handed out.
        self.drain(out);
        res
    }

    /// The start record, once the session exists.
    pub fn start(&self) -> Option<StartRecord> {
        self.session.as_ref().map(|s| s.start)
    }

    /// Flushes the remaining rows and returns the whole encoding.
    pub fn finish(mut self, out: &mut Vec<Row>) -> Result<Encoded, EncodeError> {
        let traj = Trajectory::new(self.times.clone(), self.q.clone())
            .map_err(|_| EncodeError::BadParameter("sample"))?;
        let whole = Session::new(&traj, &self.p)?;
        let s = self.session.get_or_insert(whole);
        s.end_tick = Session::end_tick(&traj, &s.cfg);
        let mut res = Ok(());
        loop {
            match s.step(&self.times, &self.q) {
                Ok(true) => {}
                Ok(false) => break,
                Err(e) => {
                    res = Err(e);
                    break;
                }
            }
        }
        self.drain(out);
        res?;
        Ok(self.session.take().expect("session exists").finish())
    }
}
