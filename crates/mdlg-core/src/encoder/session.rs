//! The encoder's state between rows ([`Session`], shared by
//! [`encode`](super::encode) and [`OnlineEncoder`](super::OnlineEncoder)),
//! what every search needs from it (knots, the samples a row covers, the
//! switch points), and the dispatch of each row to its search.

use super::fit::{Fitter, Interval, Pool};
use super::params::{validate, Effort, EncodeError, EncoderParams, Spans, LATE};
use super::Encoded;
use crate::poly::{Law, State};
use crate::stream::{member_iter, Row, Schedule, StartRecord, StreamConfig, MAX_JOINTS};
use crate::trajectory::Trajectory;
use alloc::vec::Vec;

/// A sample within this much \[s\] before a knot belongs to the segment
/// starting there (sample times carry rounding from their source).
pub(super) const KNOT_EPS: f64 = 1e-9;

/// Growth of the candidate row lengths from one try to the next.
const LEN_GROWTH: f64 = 1.15;

/// A scan over growing lengths stops after this many failing lengths in a
/// row (longer ones fail too, nearly always).
pub(super) const MAX_FAILS: u32 = 3;

/// The input every search reads: sample times `t` and positions `q[j][k]`.
#[derive(Clone, Copy)]
pub(super) struct Samples<'a> {
    pub t: &'a [f64],
    pub q: &'a [Vec<f64>],
}

/// A candidate row, its bits and the joints' end states after it.
#[derive(Clone, Copy)]
pub(super) struct RowChoice {
    pub bits: u32,
    pub row: Row,
    pub ends: [State; MAX_JOINTS],
}

/// A law row planned to follow the row just emitted.
#[derive(Clone, Copy, Debug)]
pub(super) struct LawPlan {
    /// Start and end tick.
    pub at: u64,
    pub end: u64,
    pub law: Law,
}

/// The samples a row covers: `lo..hi` (late samples included, see
/// [`Session::late`]), from knot time `ka` to `kb` \[s\].
#[derive(Clone, Copy)]
pub(super) struct RowSpan {
    pub lo: usize,
    pub hi: usize,
    pub ka: f64,
    pub kb: f64,
}

impl RowSpan {
    /// The fit interval of a joint that starts the row in `start`.
    pub fn from(&self, start: State) -> Interval {
        Interval {
            lo: self.lo,
            hi: self.hi,
            t0: self.ka,
            dur: self.kb - self.ka,
            start,
        }
    }
}

/// Candidate row lengths up to `max_len` \[ticks\]: 1, then ×[`LEN_GROWTH`]
/// (at least +1) per try, ending on `max_len`.
pub(super) fn geometric_lengths(max_len: u64) -> Vec<u64> {
    let mut out = Vec::new();
    let mut len = 1u64;
    loop {
        out.push(len);
        if len >= max_len {
            break;
        }
        len = (len + 1).max((len as f64 * LEN_GROWTH) as u64).min(max_len);
    }
    out
}

/// The look-aheads' estimate of what follows a candidate: over
/// [`geometric_lengths`] up to `max_len`, the span whose `bits(len)` (None:
/// nothing passes) costs the fewest bits per tick (the longer of equal
/// rates), as (bits, span); the scan stops after [`MAX_FAILS`] failing
/// lengths in a row.
pub(super) fn cheapest_rate(
    max_len: u64,
    mut bits: impl FnMut(u64) -> Option<u32>,
) -> Option<(u32, u64)> {
    let mut best: Option<(f64, u32, u64)> = None;
    let mut fails = 0;
    for len in geometric_lengths(max_len) {
        match bits(len) {
            Some(b) => {
                fails = 0;
                let rate = f64::from(b) / len as f64;
                if best.is_none_or(|x| rate <= x.0) {
                    best = Some((rate, b, len));
                }
            }
            None => {
                fails += 1;
                if fails >= MAX_FAILS {
                    break;
                }
            }
        }
    }
    best.map(|(_, b, l)| (b, l))
}

/// The candidate lengths a row search scans: geometric, and those ending
/// on the row window's likely switch points ([`kink_ticks`], relative to
/// the row's start).
pub(super) struct Lengths {
    pub geo: Vec<u64>,
    pub kinks: Vec<u64>,
}

/// The encoder's state between rows.
pub(super) struct Session {
    pub cfg: StreamConfig,
    pub p: EncoderParams,
    pub start: StartRecord,
    pub rows: Vec<Row>,
    pub state: [State; MAX_JOINTS],
    pub sched: Schedule,
    pub end_tick: u64,
    pub t0: f64,
    /// The previous row's span \[ticks\] (the fast search starts there).
    pub last_len: u64,
    /// The fast search's first direction from the previous span (longer?).
    pub up_first: core::cell::Cell<bool>,
    /// Fit buffers kept from row to row.
    pool: Pool,
    /// A law row planned to follow the row just emitted.
    pub law_plan: Option<LawPlan>,
    /// End ticks a law row was already tried for (each is tried once).
    pub law_tried: Vec<u64>,
    /// The shared search keeps the longest row whose bits per tick are
    /// within this fraction of the lowest rate it has seen
    /// ([`LONG_ROW_BIAS`] in the full search's long-row variants, else 0:
    /// the lowest rate, the longest row on a tie).
    pub row_bias: f64,
}

/// [`Session::row_bias`] of the full search's long-row variants. The
/// greedy row search judges a row by its own bits per tick, blind to what
/// its end costs the rows after it; a slight preference for longer rows
/// (fewer knots) takes another path through the same candidates, and
/// the pick keeps whichever stream is shorter. Measured as the only
/// rule (`mdlg encode --json` wire bits, the 56 runs of the suite, a
/// looser form of it): 0.92–0.98 of the plain search's bits on
/// TOPP-RA-like paths, up to 1.05 on the paper's circles at 1e-5; hence a
/// variant beside the plain search, not a replacement. As a variant
/// (README, § The full search on several cores): 0.95–0.98 on six of the
/// 56 runs (`path` seeds 1–3 and `toppra_path_2` at 1e-4, `toppra_path_1`
/// and `_3` at 1e-5), the same bits elsewhere, for 12 % more instructions
/// on `toppra_path_1` and 63 % on PVT5 (callgrind, 1e-5).
pub(super) const LONG_ROW_BIAS: f64 = 0.02;

/// Ticks at which the motion likely switches (a jump in acceleration: a
/// planner's phase change): local maxima of the summed third difference that
/// stand far above its median, and each neighbouring tick. Row lengths ending
/// there join the search's candidates.
pub(super) fn kink_ticks(t: &[f64], q: &[&[f64]], t0: f64, tick: f64) -> Vec<u64> {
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
        if is_max && score[i] > KINK_OVER_MEDIAN * median && score[i] > 0.0 {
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

/// Samples the start velocity is estimated from (the online encoder waits
/// for them before it writes the start record).
pub(super) const START_FIT_SAMPLES: usize = 16;

/// The velocity at the first sample \[rad/s\]: the slope at `t[0]` of the
/// least-squares cubic through the first [`START_FIT_SAMPLES`] samples
/// (normal equations on time scaled to 0..1, factored by Cholesky); 0 when
/// there are too few samples or the fit is singular.
pub(super) fn start_velocity(t: &[f64], q: &[f64]) -> f64 {
    use crate::poly::MAX_COEFS;
    let m = t.len().min(START_FIT_SAMPLES);
    if m < 3 {
        return 0.0;
    }
    let n = (m - 1).min(4);
    let span = t[m - 1] - t[0];
    let mut g = [[0.0; MAX_COEFS]; MAX_COEFS];
    let mut h = [0.0; MAX_COEFS];
    for (&tk, &qk) in t[..m].iter().zip(&q[..m]) {
        let x = (tk - t[0]) / span;
        let mut b = [1.0; 4];
        for i in 1..n {
            b[i] = b[i - 1] * x;
        }
        for i in 0..n {
            h[i] += b[i] * (qk - q[0]);
            for j in 0..=i {
                g[i][j] += b[i] * b[j];
            }
        }
    }
    if !crate::linalg::cholesky_solve(&mut g, &mut h, n) {
        return 0.0;
    }
    h[1] / span
}

/// Each joint's start velocity in units of [`StartRecord::velocity_unit`]:
/// 0 where the first samples barely move (below this the first segments
/// absorb the drift for less than the velocity field costs, and a
/// planner's rest stays a rest).
pub(super) fn start_velocities(
    traj: &Trajectory,
    cfg: &StreamConfig,
    tol: f64,
) -> [i64; MAX_JOINTS] {
    let vu = StartRecord::velocity_unit(cfg);
    let mut v0 = [0i64; MAX_JOINTS];
    for (j, z) in v0.iter_mut().enumerate().take(traj.joints()) {
        let v = start_velocity(traj.times(), traj.joint(j));
        let zv = crate::math::round(v / vu);
        if crate::math::abs(v) * START_FIT_SAMPLES as f64 * cfg.tick() >= 0.5 * tol
            && crate::math::abs(zv) <= crate::stream::MAX_COEF_MAGNITUDE as f64
        {
            *z = zv as i64;
        }
    }
    v0
}

/// A switch point's score stands this many times above the median score.
const KINK_OVER_MEDIAN: f64 = 8.0;

impl Session {
    pub fn new(traj: &Trajectory, p: &EncoderParams) -> Result<Self, EncodeError> {
        let cfg = validate(traj, p)?;
        let q = cfg.unit();
        let mut p0 = [0i64; MAX_JOINTS];
        let t0 = traj.times()[0];
        for j in 0..traj.joints() {
            let z = crate::math::round(traj.joint(j)[0] / q);
            if crate::math::abs(z) > crate::stream::MAX_COEF_MAGNITUDE as f64 {
                return Err(EncodeError::PositionRange { joint: j });
            }
            p0[j] = z as i64;
        }
        let v0 = if p.start_velocity {
            start_velocities(traj, &cfg, p.tol)
        } else {
            [0; MAX_JOINTS]
        };
        let start = StartRecord {
            config: cfg,
            p0,
            v0,
        };
        let mut state = [State::default(); MAX_JOINTS];
        for (j, st) in state.iter_mut().enumerate().take(traj.joints()) {
            *st = start.state(j);
        }
        let end_tick = Self::end_tick(traj, &cfg);
        Ok(Self {
            cfg,
            p: *p,
            start,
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
            row_bias: 0.0,
        })
    }

    /// The last knot: the first tick not before the last sample.
    pub fn end_tick(traj: &Trajectory, cfg: &StreamConfig) -> u64 {
        let (t0, tl) = (traj.times()[0], traj.times()[traj.len() - 1]);
        let e = crate::math::round((tl - t0) / cfg.tick()).max(1.0) as u64;
        if t0 + e as f64 * cfg.tick() < tl {
            e + 1
        } else {
            e
        }
    }

    /// The time of knot `tick` \[s\].
    pub fn knot(&self, tick: u64) -> f64 {
        self.t0 + tick as f64 * self.cfg.tick()
    }

    /// The first sample of a segment starting at knot `tick`.
    pub fn first_sample(&self, t: &[f64], tick: u64) -> usize {
        let ka = self.knot(tick);
        t.partition_point(|&x| x < ka - KNOT_EPS)
    }

    /// One past the last sample of a segment ending at knot `tick`.
    pub fn end_sample(&self, t: &[f64], tick: u64) -> usize {
        let kb = self.knot(tick);
        t.partition_point(|&x| x <= kb + self.late())
    }

    /// The samples a row from `tick` of span `len` covers.
    pub fn row_samples(&self, t: &[f64], tick: u64, len: u64) -> RowSpan {
        RowSpan {
            lo: self.first_sample(t, tick),
            hi: self.end_sample(t, tick + len),
            ka: self.knot(tick),
            kb: self.knot(tick + len),
        }
    }

    /// How far past its end a segment is also checked \[s\]: samples that
    /// late belong to both it and the next segment. The next segment starts
    /// with this one's end state and can barely move a sample that close to
    /// its start (by τ² times its coefficients), so it must already be
    /// within tol there: on jittered sampling a sample 9 µs after a knot
    /// otherwise makes the next segment unencodable.
    pub fn late(&self) -> f64 {
        LATE * self.cfg.tick()
    }

    /// The tick the next row starts at.
    pub fn tick(&self) -> u64 {
        self.sched.start()
    }

    /// Longest span \[ticks\] of the row at the current tick.
    pub fn max_len(&self) -> u64 {
        (self.end_tick - self.tick()).min(u64::from(self.p.max_ticks))
    }

    /// Emits the next row from the samples (`q[j][k]`): a segment for each
    /// joint whose segment ends earliest. The caller guarantees that
    /// samples reach at least `max_ticks` beyond the row's start, or the
    /// end of the trajectory. Returns false when the stream is complete.
    pub fn step(&mut self, t: &[f64], q: &[Vec<f64>]) -> Result<bool, EncodeError> {
        let pool = core::mem::take(&mut self.pool);
        let mut fitter = Fitter::new(self.cfg, &self.p, t, pool);
        let res = self.step_with(&mut fitter, Samples { t, q });
        self.pool = fitter.into_pool();
        res
    }

    fn step_with(&mut self, fitter: &mut Fitter<'_>, s: Samples<'_>) -> Result<bool, EncodeError> {
        let tick = self.tick();
        if tick >= self.end_tick {
            return Ok(false);
        }
        let max_len = self.max_len();
        // Switch points within this row's look-ahead window only, so that
        // the online encoder (which sees no further) finds the same ones.
        let win_hi = self.end_sample(s.t, tick + max_len);
        fitter.window_hi = win_hi;
        // An online encoder before `finish` has a prefix of the samples
        // (its end unknown): the last one it has is no trajectory end.
        fitter.complete = self.end_tick != u64::MAX;
        if self.p.effort == Effort::Fast {
            let (row, ends) = self.fast_row(fitter, s, max_len)?;
            self.last_len = u64::from(row.ticks[self.first_member(&row)]);
            self.emit(row, ends);
            return Ok(true);
        }
        if let Some(plan) = self.law_plan.take() {
            if plan.at == tick {
                let state = self.state;
                if let Some(c) =
                    self.try_law_row(fitter, s, (tick, &state), plan.end - tick, plan.law)
                {
                    self.emit(c.row, c.ends);
                    return Ok(true);
                }
            }
        }
        let lo = self.first_sample(s.t, tick);
        let all: Vec<&[f64]> = s.q.iter().map(|c| &c[lo..win_hi]).collect();
        let kinks = kink_ticks(&s.t[lo..win_hi], &all, self.t0, self.cfg.tick())
            .into_iter()
            .filter(|&k| k > tick && k - tick <= max_len)
            .map(|k| k - tick)
            .collect();
        let lens = Lengths {
            geo: geometric_lengths(max_len),
            kinks,
        };
        let (row, ends) = if self.p.spans == Spans::PerJoint {
            self.per_joint_row(fitter, s, &lens)?
        } else {
            self.shared_row(fitter, s, &lens, max_len, win_hi)?
        };
        self.emit(row, ends);
        Ok(true)
    }

    /// Appends `row` and moves every joint to its end state.
    fn emit(&mut self, row: Row, ends: [State; MAX_JOINTS]) {
        self.rows.push(row);
        self.state = ends;
        self.sched.advance(&row);
    }

    /// The row's first member joint (0 if none).
    pub fn first_member(&self, row: &Row) -> usize {
        member_iter(row.members, self.cfg.joints)
            .next()
            .unwrap_or(0)
    }

    /// The error when not even a one-tick row passes: the first member
    /// joint without a passing block (never emit a row that misses tol).
    pub fn unencodable(&self, fitter: &mut Fitter<'_>, s: Samples<'_>) -> EncodeError {
        let tick = self.tick();
        let span = self.row_samples(s.t, tick, 1);
        let joint = member_iter(self.sched.members(), self.cfg.joints)
            .find(|&j| {
                fitter
                    .best_block(&s.q[j], span.from(self.state[j]))
                    .is_none()
            })
            .unwrap_or(0);
        EncodeError::Unencodable { joint, tick }
    }

    pub fn finish(self) -> Encoded {
        Encoded {
            start: self.start,
            rows: self.rows,
            t0: self.t0,
            atoms: self.p.atoms,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_util::sampled;
    use super::*;

    #[test]
    fn geometric_lengths_grow_and_end_on_the_limit() {
        assert_eq!(geometric_lengths(1), [1]);
        for max in [2, 7, 100, 4096] {
            let l = geometric_lengths(max);
            assert_eq!((l[0], *l.last().unwrap()), (1, max));
            assert!(l.windows(2).all(|w| w[1] > w[0]));
            // Never more than ×1.15 + 1 per step.
            assert!(l
                .windows(2)
                .all(|w| w[1] as f64 <= (w[0] as f64 * LEN_GROWTH).max(w[0] as f64 + 1.0)));
        }
    }

    #[test]
    fn kink_ticks_find_an_acceleration_jump() {
        // Constant acceleration, then cruising from t = 0.25 s (tick 250).
        let traj = sampled(600, 2, |j, t| {
            let a = 1.0 + j as f64;
            if t < 0.25 {
                0.5 * a * t * t
            } else {
                0.5 * a * 0.0625 + a * 0.25 * (t - 0.25)
            }
        });
        let cols: Vec<&[f64]> = traj.columns().iter().map(|c| &c[..]).collect();
        let k = kink_ticks(traj.times(), &cols, 0.0, 1e-3);
        assert!(k.contains(&250), "{k:?}");
        assert!(!k.iter().any(|&x| (20..240).contains(&x)), "{k:?}");
        // Smooth motion has none.
        let smooth = sampled(600, 1, |_, t| crate::math::sin(3.0 * t));
        let cols: Vec<&[f64]> = smooth.columns().iter().map(|c| &c[..]).collect();
        assert!(kink_ticks(smooth.times(), &cols, 0.0, 1e-3).is_empty());
    }

    #[test]
    fn a_row_covers_the_samples_of_its_span_and_the_late_ones() {
        let traj = sampled(50, 1, |_, t| t);
        let s = Session::new(&traj, &EncoderParams::DEFAULT).unwrap();
        let span = s.row_samples(traj.times(), 10, 5);
        assert_eq!((span.lo, span.hi), (10, 16));
        assert!(crate::math::abs(span.kb - span.ka - 5e-3) < 1e-12);
        assert_eq!(s.end_tick, 49);
    }
}
