//! The encoder's parameters, their checks and the errors it returns.

use super::predictors::detect_predictors;
use crate::poly::{Continuity, MAX_BUBBLES};
use crate::stream::{LearnedAtoms, Predictors, StreamConfig, MAX_JOINTS};
use crate::trajectory::Trajectory;

/// Encoder parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EncoderParams {
    /// Maximum error at every input sample \[rad\]. Default 1e-4.
    pub tol: f64,
    /// Continuity at joins. Default C1.
    pub continuity: Continuity,
    /// Most bubble terms per segment, 0 ..= [`MAX_BUBBLES`]. Default
    /// [`MAX_BUBBLES`].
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
    /// How many of the cheapest candidate segments (per-joint spans) or
    /// rows (shared spans), by bits per tick, are judged together with the
    /// best segment or row that would follow each, 1 ..= 64 (1: plain
    /// greedy). Default [`DEFAULT_LOOKAHEAD`].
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
    /// Declare each joint's start velocity in the start record where the
    /// first samples move (a lap cut from a cyclic motion, a recording
    /// begun mid-move) instead of starting at rest and catching up in the
    /// first segments. The full search then also encodes from rest and
    /// keeps the shorter stream. Default true.
    pub start_velocity: bool,
    /// Where a pilot run of the fast search says it pays ([`encode`](super::encode)
    /// only), let segments take up to [`MAX_BUBBLES`] bubbles and
    /// [`SMOOTH_MAX_TICKS`] ticks whatever `max_bubbles` and `max_ticks`
    /// say: one long high-degree segment per joint is what a smooth lap
    /// (no phase structure) costs least as. Where a planner switches
    /// phases such segments cost more (`mdlg gen ptp` at 1e-5: 23 % more
    /// wire bits with them always on). Default true.
    pub smooth_segments: bool,
    /// Where every joint is exactly piecewise cubic with one jerk
    /// magnitude (a jerk-limited planner's S-curves), also code the
    /// trajectory as jerk profiles ([`crate::poly::JerkProfile`]: per
    /// phase a direction and a length to 1/1024 tick) and keep that
    /// stream where it is shorter (full search only). Default true.
    pub jerk_profiles: bool,
}

/// Default [`EncoderParams::max_bubbles`]: more bubbles per segment cost
/// bits on planner output (see [`EncoderParams::smooth_segments`]).
pub const DEFAULT_MAX_BUBBLES: usize = crate::stream::NARROW_BUBBLES;

/// Longest segment of a smooth trajectory \[ticks\]
/// ([`EncoderParams::smooth_segments`]).
pub const SMOOTH_MAX_TICKS: u32 = 16384;

/// Default [`EncoderParams::end_pull_growth`]. Measured with
/// `mdlg encode --json` on the generated trajectories (`mdlg gen`): against
/// 0, 20–27 % fewer stream bits on `ptp` and `path` at 1e-4 rad, 13–22 % at
/// 1e-5 rad, 3 % on `demo`.
pub const END_PULL_SQRT: f64 = 2.0;

/// Samples up to this fraction of a tick after a segment's end are checked
/// against it too (see `session::Session::late`).
pub(super) const LATE: f64 = 0.5;

/// Default [`EncoderParams::lookahead`]. Measured with `mdlg encode --json`
/// on `mdlg gen ptp|path|demo --seed 2|3` (sum of wire bits of the six, at
/// 1e-4 / 1e-5 rad): 1 → 125,516 / 203,735; 8 → 117,975 / 179,945; 12 →
/// 117,649 / 179,690; 16 → 118,105 / 180,791 (and every candidate, on seed
/// 1, worse than 8 at 60× the time): the greedy choice by rate alone lets a
/// joint end where its next segment gets expensive. The shared-span search
/// (`mdlg encode --spans shared --lookahead N`, sum of wire bits over `path`
/// seeds 1–3, `demo` and `ptp` seeds 1–2, 1e-4 and 1e-5, before its
/// 1 % margin, `search::shared`'s `FOLLOW_MARGIN`): 1 → 128,943;
/// 2 → 122,074; 4 → 116,748; 8 → 113,656; 16 → 114,316.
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
    /// [`encode`](super::encode) tries both and keeps the shorter stream;
    /// [`OnlineEncoder`](super::OnlineEncoder), which cannot wait to compare, uses shared spans.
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
    /// rows gets stuck (no row passes), [`encode`](super::encode) falls back to the full
    /// search; [`OnlineEncoder`](super::OnlineEncoder) returns the error.
    Fast,
}

impl Default for EncoderParams {
    fn default() -> Self {
        Self::DEFAULT
    }
}

impl EncoderParams {
    /// The defaults, each documented at its field (usable in `const`
    /// items; [`Default::default`] returns it).
    pub const DEFAULT: Self = Self {
        tol: 1e-4,
        continuity: Continuity::C1,
        max_bubbles: DEFAULT_MAX_BUBBLES,
        max_ticks: 4096,
        end_pull_growth: END_PULL_SQRT,
        spans: Spans::Best,
        lookahead: DEFAULT_LOOKAHEAD,
        effort: Effort::Best,
        warps: true,
        atoms: None,
        laws: true,
        predict: true,
        start_velocity: true,
        smooth_segments: true,
        jerk_profiles: true,
    };
}

/// Why a trajectory could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// `tol` not finite and positive, or outside 10⁻¹⁸ ..= 10¹⁸ rad.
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

pub(super) fn validate(traj: &Trajectory, p: &EncoderParams) -> Result<StreamConfig, EncodeError> {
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
        wide: p.max_bubbles > crate::stream::NARROW_BUBBLES,
        profiles: false,
    })
}
