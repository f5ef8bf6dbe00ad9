//! Jerk-profile streams: a trajectory whose every joint is exactly
//! piecewise cubic with one jerk magnitude — what a jerk-limited planner
//! (Ruckig, a drive's S-curve generator) emits — coded as the planner built
//! it: per joint its jerk `J` once, then per phase its direction (+J, 0,
//! −J) and its length to 1/1024 tick ([`crate::poly::JerkProfile`]).
//!
//! A polynomial on the tick grid follows such a trajectory only with a
//! segment per phase, and the planner's switches fall between samples, so
//! each segment needs extra terms to bend where the jerk jumps; a profile
//! places the switch itself.
//!
//! **Detection.** Third differences of the samples are the jerk of each
//! window of four samples; a joint qualifies when every window is `±J`
//! or 0 within 0.2 % of `J`, but for the few windows a switch falls into.
//! Each switch is the root of the difference between the cubics on either
//! side of its windows (a triple root for one switch; two switches closer
//! than a tick, `−J → 0 → +J`, solve a quadratic), to about 10⁻⁵ tick on
//! 12-digit data; where the windows next to the switch fail (a switch a
//! hair inside a window, its jerk within the level tolerance), the windows
//! one further out. A transition no switch model explains (a blend, a
//! glitch) is an unknown phase, which polynomial blocks code, up to four
//! of them and one per 4,096 samples; more, and the joint is not a
//! profile. A switch straight from one move's jerk to another's of a
//! different magnitude is moved to a whole tick, where a block can end (a
//! block has one `J`): the fraction of a tick on the far side becomes a
//! phase of the larger magnitude that changes the acceleration as much.
//!
//! **Coding.** Each joint's timeline is cut into blocks at ticks in its
//! rests (staggered by joint, so that a row carries one or two joints);
//! each block starts from the state the joint decoded from the previous
//! one, so rounding never accumulates: the phase lengths are rounded, then
//! moved a unit at a time while that lowers the largest error over the
//! block and the samples after it that its end state runs into (every
//! one up to 2,048 ticks past it, every eighth beyond). A block
//! that still misses tol (switches placed to 1/8192 tick leave an
//! acceleration error that grows quadratically over a long no-jerk phase
//! after them) gives its longest no-jerk phase to a polynomial block of the
//! encoder's own fit, whose end terms take the state back onto the data,
//! and codes the parts before and after it the same way; a span with no
//! such phase is polynomial blocks (halved where one does not pass). The
//! stream is then decoded and every sample checked with the joint's
//! arithmetic, as for every other stream; where any step fails, there is
//! no profile stream and the other searches' stream stands.

use super::{params::validate, Encoded, EncoderParams, Spans};
use crate::poly::{Continuity, State, MAX_PHASES};
use crate::stream::{
    profile_segment, Block, Predictors, ProfileBlock, Row, Schedule, StartRecord, StreamConfig,
    MAX_JOINTS, MAX_PROFILE_RES, MAX_ROW_BITS,
};
use crate::trajectory::Trajectory;
use alloc::vec::Vec;

/// A window's jerk is a level (−1, 0, +1 times `J`) within this fraction of
/// `J`.
const LEVEL_TOL: f64 = 2e-3;

/// Most phases the cuts give a block where a no-jerk phase allows: one
/// planner move (seven phases and the rest after it); longer blocks
/// carry more rounding into their later phases.
const BLOCK_PHASES: usize = 8;

/// How far past a block its fit looks, at most \[ticks\]: the next block
/// inherits its end state, and a cruise that follows carries a velocity
/// error for as long as it lasts.
const LOOKAHEAD: f64 = 8192.0;

/// Past a block, its fit answers for every sample up to this many ticks,
/// then for every [`FAR_STRIDE`]-th (the far ones steer the end state, and
/// a cruise's error grows smoothly).
const NEAR: usize = 2048;
const FAR_STRIDE: usize = 8;

/// Switch times one block fit solves for at most (its own and the next
/// blocks'): the normal equations' size.
const ALL: usize = crate::poly::MAX_COEFS;

/// Longest plain row (as the other searches).
const ROW_BITS: u32 = super::search::PLAIN_ROW_BITS;

/// A joint's detected profile: its phases as (start \[ticks from the first
/// sample\], jerk \[rad per tick³\]); the jerk is 0 or ±J, J per move
/// (a planner that synchronises joints by scaling each move's jerk), or NaN
/// over a transition no switch model explains (polynomial blocks code it).
struct Detected {
    phases: Vec<(f64, f64)>,
    /// Per phase: its start is fixed ([`remnants`]: a whole tick, or
    /// derived from one), not refined by the block fits.
    fixed: Vec<bool>,
}

impl Detected {
    /// No phase is unknown: the data are jerk-limited throughout.
    fn exact(&self) -> bool {
        !self.phases.iter().any(|p| p.1.is_nan())
    }

    /// The jerk magnitude of the phases overlapping ticks `a .. b`, if
    /// they share one (within [`SAME_J`]); `Some(None)` if all are no-jerk.
    fn magnitude(&self, a: f64, b: f64) -> Option<Option<f64>> {
        let ph = &self.phases;
        let mut mag: Option<(f64, f64)> = None; // (first, sum / count)
        let mut count = 0.0;
        for (i, &(s, v)) in ph.iter().enumerate() {
            let end = ph.get(i + 1).map_or(f64::INFINITY, |p| p.0);
            if end <= a || s >= b || v == 0.0 {
                continue;
            }
            if v.is_nan() {
                // An unknown phase: no profile block covers it.
                return None;
            }
            let m = crate::math::abs(v);
            match &mut mag {
                None => mag = Some((m, m)),
                Some((first, sum)) => {
                    if crate::math::abs(m - *first) > SAME_J * *first {
                        return None;
                    }
                    *sum += m;
                }
            }
            count += 1.0;
        }
        Some(mag.map(|(_, sum)| sum / count))
    }
}

/// Phases of one block share one jerk magnitude within this fraction.
const SAME_J: f64 = 1e-3;

/// A jerk-profile stream ([`encode`]).
pub(super) struct Profiled {
    pub enc: Encoded,
    /// Every transition of every joint was a switch (no unknown phase):
    /// the data are jerk-limited throughout.
    pub exact: bool,
}

/// The jerk-profile stream of `traj`, if every joint is one and it passes
/// the check at every sample; `None` otherwise (and for parameters it does
/// not serve: a span search asked for, learned atoms, jittered samples, a
/// start in motion). The stream is C2 whatever continuity was asked for
/// (C2 is the strongest).
pub(super) fn encode(traj: &Trajectory, p: &EncoderParams) -> Option<Profiled> {
    encode_on(traj, p, 1, None::<fn()>).map(|(pr, _)| pr)
}

/// [`encode`] with the joints coded on up to `threads` threads (std; the
/// joints are coded independently, so the stream is the same), and
/// `beside`, where given, run as one more job after the joints' (the
/// last handed out, so that it fills the time a thread would wait for the
/// others) where every joint's data are jerk-limited throughout, the one
/// case its result is for ([`Profiled::exact`]; `None` beside the stream
/// otherwise).
pub(super) fn encode_on<S: Send>(
    traj: &Trajectory,
    p: &EncoderParams,
    threads: usize,
    beside: Option<impl Fn() -> S + Sync>,
) -> Option<(Profiled, Option<S>)> {
    // The default search only: `Spans::Shared` / `PerJoint` ask for one
    // span search, and a profile stream is neither.
    if !p.jerk_profiles || p.spans != Spans::Best || p.atoms.is_some() || traj.len() < 16 {
        return None;
    }
    let base = validate(traj, p).ok()?;
    let cfg = StreamConfig {
        cont: Continuity::C2,
        atoms: None,
        warps: false,
        laws: false,
        pred: Predictors::default(),
        wide: false,
        profiles: true,
        ..base
    };
    let t = traj.times();
    let tick = cfg.tick();
    // Samples on the tick grid (what the phase arithmetic assumes).
    if t.iter()
        .enumerate()
        .any(|(k, &x)| crate::math::abs(x - t[0] - k as f64 * tick) > 1e-6 * tick)
    {
        return None;
    }
    let joints = traj.joints();
    let unit = cfg.unit();
    // Detection first (a pass over the samples): a joint that is not a
    // profile ends the search before any is coded.
    let dets: Vec<Detected> = (0..joints)
        .map(|j| detect(traj.joint(j)))
        .collect::<Option<_>>()?;
    let joint = |j: usize| -> Option<CodedJoint> {
        let q = traj.joint(j);
        let det = &dets[j];
        let exact = det.exact();
        let p0 = crate::math::round(q[0] / unit) as i64;
        let start = State {
            p: p0 as f64 * unit,
            v: 0.0,
            a: 0.0,
        };
        Some(CodedJoint {
            p0,
            blocks: code_joint(&cfg, det, q, t, start, j, p)?,
            exact,
        })
    };
    // The costliest joints first (a joint's fits grow with its phases), so
    // that the threads finish together; the job beside them last.
    let mut joints_first: Vec<usize> = (0..joints).collect();
    joints_first.sort_by_key(|&j| core::cmp::Reverse(dets[j].phases.len()));
    let mut order: Vec<Job> = joints_first.into_iter().map(Job::Joint).collect();
    let beside = beside.filter(|_| dets.iter().all(Detected::exact));
    if beside.is_some() {
        order.push(Job::Beside);
    }
    let done = each_job(&order, threads, |job| match job {
        Job::Joint(j) => joint(j).map(Done::Joint),
        Job::Beside => beside.as_ref().map(|f| Done::Beside(f())),
    })?;
    let mut p0 = [0i64; MAX_JOINTS];
    let mut blocks: Vec<Vec<(u32, Block)>> = Vec::with_capacity(joints);
    let mut exact = true;
    let mut aside = None;
    for d in done {
        match d {
            Done::Joint(c) => {
                p0[blocks.len()] = c.p0;
                blocks.push(c.blocks);
                exact &= c.exact;
            }
            Done::Beside(x) => aside = Some(x),
        }
    }
    let start = StartRecord::at_rest(cfg, p0);
    let rows = assemble(&cfg, &blocks)?;
    let e = Encoded {
        start,
        rows,
        t0: t[0],
        atoms: None,
    };
    // The joint's arithmetic at every sample, as for every stream.
    let segs = super::segments(&e.start, &e.rows, None, e.t0);
    for (j, js) in segs.iter().enumerate() {
        let q = traj.joint(j);
        let mut i = 0;
        // Each segment prepared once ([`crate::poly::Segment::pos_at`]
        // bit for bit).
        let mut prep = crate::poly32::Prepared::new(js.first()?);
        for (k, &x) in t.iter().enumerate() {
            if i + 1 < js.len() && x > js[i].t0 + js[i].dur + 1e-9 * tick {
                while i + 1 < js.len() && x > js[i].t0 + js[i].dur + 1e-9 * tick {
                    i += 1;
                }
                prep = crate::poly32::Prepared::new(&js[i]);
            }
            let tau = crate::poly32::tau(x - js[i].t0, prep.dur32());
            // NaN fails too.
            let within = crate::math::abs(prep.pos(tau) - q[k]) <= p.tol;
            if !within {
                return None;
            }
        }
    }
    Some((Profiled { enc: e, exact }, aside))
}

/// One joint of a profile stream ([`encode_on`]).
struct CodedJoint {
    /// Its start position \[units\].
    p0: i64,
    /// Its blocks and their ticks.
    blocks: Vec<(u32, Block)>,
    /// It had no unknown phase.
    exact: bool,
}

/// A job of [`encode_on`]'s: a joint to code, or the job beside them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Job {
    Joint(usize),
    Beside,
}

/// A finished [`Job`].
enum Done<S> {
    Joint(CodedJoint),
    Beside(S),
}

/// `f` of every job (`order`: the jobs, in the order to hand them out), in
/// the order of [`Job`] (the joints in theirs), `None` if any is; on up to
/// `threads` threads with std (the first `None` stops the others at their
/// next job).
fn each_job<T: Send>(
    order: &[Job],
    threads: usize,
    f: impl Fn(Job) -> Option<T> + Sync,
) -> Option<Vec<T>> {
    let jobs = order.len();
    #[cfg(feature = "std")]
    if threads > 1 && jobs > 1 {
        use core::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
        let next = AtomicUsize::new(0);
        let failed = AtomicBool::new(false);
        let mut done: Vec<(Job, T)> = std::thread::scope(|sc| {
            let workers: Vec<_> = (0..threads.min(jobs))
                .map(|_| {
                    sc.spawn(|| {
                        let mut mine = Vec::new();
                        while !failed.load(Ordering::Relaxed) {
                            let Some(&j) = order.get(next.fetch_add(1, Ordering::Relaxed)) else {
                                break;
                            };
                            match f(j) {
                                Some(x) => mine.push((j, x)),
                                None => failed.store(true, Ordering::Relaxed),
                            }
                        }
                        mine
                    })
                })
                .collect();
            workers
                .into_iter()
                .flat_map(|w| w.join().expect("a profile job panicked"))
                .collect()
        });
        if failed.load(Ordering::Relaxed) {
            return None;
        }
        done.sort_by_key(|(j, _)| *j);
        return Some(done.into_iter().map(|(_, x)| x).collect());
    }
    let _ = threads;
    let mut sorted = order.to_vec();
    sorted.sort_unstable();
    sorted.into_iter().map(f).collect()
}

/// The cubic through samples `x` at `u0, u0 + 1, u0 + 2, u0 + 3`, as
/// monomial coefficients in `u`.
fn cubic(x: [f64; 4], u0: f64) -> [f64; 4] {
    // Newton's divided differences on unit spacing.
    let d1 = [x[1] - x[0], x[2] - x[1], x[3] - x[2]];
    let d2 = [(d1[1] - d1[0]) / 2.0, (d1[2] - d1[1]) / 2.0];
    let d3 = (d2[1] - d2[0]) / 3.0;
    // p(u) = x0 + d1₀(u − u0) + d2₀(u − u0)(u − u0 − 1) + d3(u − u0)(u − u0 − 1)(u − u0 − 2)
    let (a, b, c) = (u0, u0 + 1.0, u0 + 2.0);
    let mut p = [
        x[0] - d1[0] * a + d2[0] * a * b - d3 * a * b * c,
        0.0,
        0.0,
        0.0,
    ];
    p[1] = d1[0] - d2[0] * (a + b) + d3 * (a * b + b * c + a * c);
    p[2] = d2[0] - d3 * (a + b + c);
    p[3] = d3;
    p
}

/// A joint's profile from its samples (see the module docs), `None` if it
/// is not one.
fn detect(q: &[f64]) -> Option<Detected> {
    let n = q.len();
    let d3: Vec<f64> = (0..n - 3)
        .map(|i| q[i + 3] - 3.0 * q[i + 2] + 3.0 * q[i + 1] - q[i])
        .collect();
    let top = d3.iter().fold(0.0f64, |m, &v| m.max(crate::math::abs(v)));
    let mag = q.iter().fold(0.0f64, |m, &v| m.max(crate::math::abs(v)));
    if top <= mag * 1e-13 + 1e-300 {
        // A joint that never moves: one phase of no jerk.
        return Some(Detected {
            phases: alloc::vec![(0.0, 0.0)],
            fixed: alloc::vec![false],
        });
    }
    // Clean runs: two windows or more whose jerk stays within LEVEL_TOL of
    // the largest of the run's first; no jerk below it.
    let tolv = LEVEL_TOL * top;
    let mut runs: Vec<(usize, usize, f64)> = Vec::new(); // [from, to), jerk
    let mut i = 0;
    while i < d3.len() {
        let mut e = i + 1;
        while e < d3.len() && crate::math::abs(d3[e] - d3[i]) <= tolv {
            e += 1;
        }
        if e - i >= 2 {
            let v = d3[i..e].iter().sum::<f64>() / (e - i) as f64;
            let v = if crate::math::abs(v) <= tolv { 0.0 } else { v };
            runs.push((i, e, v));
            i = e;
        } else {
            i += 1;
        }
    }
    // One J per group of runs whose magnitudes agree within SAME_J (a
    // planner's J, or one per move where it scales them), the mean over
    // all their windows: every block of the group then reuses one J.
    let mut mags: Vec<(f64, f64)> = runs
        .iter()
        .filter(|r| r.2 != 0.0)
        .map(|r| (crate::math::abs(r.2), (r.1 - r.0) as f64))
        .collect();
    mags.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let mut groups: Vec<(f64, f64, f64)> = Vec::new(); // (first, Σw·m, Σw)
    for (m, w) in mags {
        match groups.last_mut() {
            Some(g) if m - g.0 <= SAME_J * g.0 => {
                g.1 += w * m;
                g.2 += w;
            }
            _ => groups.push((m, w * m, w)),
        }
    }
    for r in &mut runs {
        if r.2 != 0.0 {
            let m = crate::math::abs(r.2);
            let g = groups.iter().rev().find(|g| g.0 <= m).unwrap_or(&groups[0]);
            r.2 = if r.2 > 0.0 { g.1 / g.2 } else { -g.1 / g.2 };
        }
    }
    let &(from, _, first) = runs.first()?;
    if from != 0 {
        return None;
    }
    let mut phases = alloc::vec![(0.0, first)];
    let mut unknown = 0usize;
    for w in runs.windows(2) {
        let ((_, k, cur), (m, _, right)) = (w[0], w[1]);
        if crate::math::abs(right - cur) <= tolv {
            // A run split by one stray window: the same phase.
            if m - k <= 1 {
                continue;
            }
        }
        // (A run has two windows or more: k ≥ 2 and m + 4 < n.)
        let last = phases.last().map_or(0.0, |p: &(f64, f64)| p.0);
        match resolve(q, (k, m), (cur, right), tolv).filter(|s| s[0].0 > last) {
            Some(s) => phases.extend(s),
            None => {
                // No switch model explains the transition: its ticks are
                // an unknown phase, which the coder gives to polynomial
                // blocks; a joint with more of them is not a profile.
                unknown += 1;
                if unknown > MAX_UNKNOWN + n / UNKNOWN_EVERY {
                    return None;
                }
                let s = (k + 1) as f64;
                match phases.last_mut() {
                    Some(l) if s <= l.0 => l.1 = f64::NAN,
                    _ => phases.push((s, f64::NAN)),
                }
                let from = phases.last().map_or(0.0, |p| p.0);
                phases.push(((m as f64).max(from + 1.0), right));
            }
        }
    }
    Some(remnants(phases))
}

/// `phases` with each switch between two jerks of different magnitudes
/// (two moves' jerks with no no-jerk phase between) moved to a whole tick,
/// where a block can end: the fraction of a tick of the smaller magnitude
/// on the tick's far side of the switch becomes a phase of the larger one
/// that changes the acceleration as much, then no jerk to the tick (the
/// velocity differs by less than `J`·tick²/2 of the smaller `J`, which the
/// block fits' switch times take up with the rest). Without
/// it, a block across the switch has two jerks, and the tick that holds the
/// switch is a block no profile passes.
///
/// The phases it makes are fixed (`Detected::fixed`): a switch a fraction
/// of a tick from its neighbours makes the block fits' normal equations
/// near singular, and these are placed by construction.
fn remnants(phases: Vec<(f64, f64)>) -> Detected {
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(phases.len());
    let mut fixed: Vec<bool> = Vec::with_capacity(phases.len());
    for (i, &(s, v)) in phases.iter().enumerate() {
        let Some(&(s0, v0)) = i.checked_sub(1).and_then(|k| phases.get(k)) else {
            out.push((s, v));
            fixed.push(false);
            continue;
        };
        let n0 = out.len();
        let (m0, m) = (crate::math::abs(v0), crate::math::abs(v));
        let conflict = v0 != 0.0
            && v != 0.0
            && !v0.is_nan()
            && !v.is_nan()
            && crate::math::abs(m - m0) > SAME_J * m0.min(m);
        let (lo, hi) = (crate::math::floor(s), crate::math::floor(s) + 1.0);
        let next = phases.get(i + 1).map_or(f64::INFINITY, |p| p.0);
        if !conflict || s == lo || lo <= s0 || hi >= next {
            out.push((s, v));
            fixed.push(false);
            continue;
        } else if m0 < m {
            // The smaller jerk before the switch: from `lo` on, the larger
            // magnitude with its sign, for as long as changes the
            // acceleration as much.
            let sign = if v0 > 0.0 { m } else { -m };
            out.push((lo, sign));
            out.push((lo + (s - lo) * m0 / m, 0.0));
            if sign != v {
                out.push((s, v));
            }
        } else {
            // The smaller after it: the larger magnitude with its sign from
            // the switch, then no jerk to `hi`.
            let sign = if v > 0.0 { m0 } else { -m0 };
            if sign != v0 {
                out.push((s, sign));
            }
            out.push((s + (hi - s) * m / m0, 0.0));
            out.push((hi, v));
        }
        fixed.resize(fixed.len() + out.len() - n0, true);
    }
    Detected { phases: out, fixed }
}

/// Unknown phases a joint may have ([`detect`]): this many, and one more
/// per this many samples.
const MAX_UNKNOWN: usize = 4;
const UNKNOWN_EVERY: usize = 4096;

/// The switches (ticks from the first sample, the jerk after each) of the
/// transition from the run of jerk `l` ending with window `k − 1` to the
/// run of jerk `r` starting with window `m`: from the cubics of those two
/// windows, or where that fails (a switch a hair inside an end window, its
/// jerk within [`LEVEL_TOL`] of the level), of the windows next to them.
fn resolve(
    q: &[f64],
    (k, m): (usize, usize),
    (l, r): (f64, f64),
    tolv: f64,
) -> Option<Vec<(f64, f64)>> {
    (0..2).find_map(|shift| {
        let (lk, rk) = (k - 1 - shift, m + shift);
        let lc = cubic(
            [q[lk], q[lk + 1], q[lk + 2], q[lk + 3]],
            -1.0 - shift as f64,
        );
        let rc = cubic(
            [q[rk], q[rk + 1], q[rk + 2], q[rk + 3]],
            (m - k + shift) as f64,
        );
        let d = [rc[0] - lc[0], rc[1] - lc[1], rc[2] - lc[2], rc[3] - lc[3]];
        let mut s = switches(d, l, r, tolv, m - k, shift as f64)?;
        for p in &mut s {
            p.0 += k as f64;
        }
        Some(s)
    })
}

/// The switches whose cubic difference is `d` (local `u`, the transition
/// windows at `0 .. w`, the cubics from `pad` windows further out) from
/// jerk `l` to `r` (equal within `tolv`: an excursion and back): one (a
/// triple root) or two through a jerk in between (0, or either side's jerk
/// or its opposite).
fn switches(d: [f64; 4], l: f64, r: f64, tolv: f64, w: usize, pad: f64) -> Option<Vec<(f64, f64)>> {
    let lo = -1.0 - pad;
    let hi = w as f64 + 3.0 + pad;
    let scale = crate::math::abs(l).max(crate::math::abs(r));
    let same = crate::math::abs(l - r) <= tolv;
    if same {
        // d = a[(u − κ₁)³ − (u − κ₂)³], through 0 or the opposite jerk.
        let mut best: Option<(f64, Vec<(f64, f64)>)> = None;
        for m in [0.0, -l] {
            if crate::math::abs(m - l) <= tolv {
                continue;
            }
            let a = (m - l) / 6.0;
            let dk = -d[2] / (3.0 * a); // κ₁ − κ₂
            if dk >= 0.0 {
                continue;
            }
            let sk = d[1] / (3.0 * a * dk); // κ₁ + κ₂
            let (k1, k2) = ((sk + dk) / 2.0, (sk - dk) / 2.0);
            if !(lo..=hi).contains(&k1) || !(lo..=hi).contains(&k2) {
                continue;
            }
            let c0 = -a * (k1 * k1 * k1 - k2 * k2 * k2);
            let miss = crate::math::abs(c0 - d[0]) + crate::math::abs(d[3]);
            if best.as_ref().is_none_or(|(e, _)| miss < *e) {
                best = Some((miss, alloc::vec![(k1, m), (k2, r)]));
            }
        }
        let (miss, s) = best?;
        return (miss <= 1e-2 * scale).then_some(s);
    }
    if w <= 3 {
        let a = (r - l) / 6.0;
        if crate::math::abs(d[3] - a) > 0.05 * crate::math::abs(a) {
            return None;
        }
        let at = -d[2] / (3.0 * d[3]);
        return (lo..=hi).contains(&at).then(|| alloc::vec![(at, r)]);
    }
    // Two switches l → m → r: d = a(u − κ₁)³ + b(u − κ₂)³.
    let mut best: Option<(f64, Vec<(f64, f64)>)> = None;
    for m in [0.0, l, r, -l, -r] {
        if crate::math::abs(m - l) <= tolv || crate::math::abs(m - r) <= tolv {
            continue;
        }
        let a = (m - l) / 6.0;
        let b = (r - m) / 6.0;
        let s1 = -d[2] / 3.0;
        let s2 = d[1] / 3.0;
        // κ₂ = (s1 − aκ₁)/b; a κ₁² + b κ₂² = s2.
        let qa = a + a * a / b;
        let qb = -2.0 * a * s1 / b;
        let qc = s1 * s1 / b - s2;
        let disc = qb * qb - 4.0 * qa * qc;
        if disc < 0.0 || qa == 0.0 {
            continue;
        }
        let sq = crate::math::sqrt(disc);
        for k1 in [(-qb - sq) / (2.0 * qa), (-qb + sq) / (2.0 * qa)] {
            let k2 = (s1 - a * k1) / b;
            if !(lo..=hi).contains(&k1) || !(lo..=hi).contains(&k2) || k2 <= k1 {
                continue;
            }
            let c0 = -(a * k1 * k1 * k1 + b * k2 * k2 * k2);
            let miss = crate::math::abs(c0 - d[0]) + crate::math::abs(a + b - d[3]);
            if best.as_ref().is_none_or(|(e, _)| miss < *e) {
                best = Some((miss, alloc::vec![(k1, m), (k2, r)]));
            }
        }
    }
    let (miss, s) = best?;
    (miss <= 1e-2 * scale).then_some(s)
}

/// Each joint's blocks ([`cuts`]), each block's phase lengths fitted from
/// the state the joint decodes from the one before and checked at its
/// samples with the joint's arithmetic.
fn code_joint(
    cfg: &StreamConfig,
    det: &Detected,
    q: &[f64],
    t: &[f64],
    start: State,
    j: usize,
    p: &EncoderParams,
) -> Option<Vec<(u32, Block)>> {
    let last = (q.len() - 1) as u32;
    let max_span = p.max_ticks.clamp(16, 4096);
    let cuts = cuts(det, last, j as u32, max_span)?;
    let mut coder = Coder {
        det,
        q,
        t,
        cfg,
        p,
        tail: PolyTail::new(cfg, p, t),
        out: Vec::with_capacity(cuts.len()),
        state: start,
        held: None,
    };
    let mut a = 0u32;
    for &(b, unknown) in &cuts {
        if unknown {
            coder.poly(a, b, 0)?;
        } else {
            coder.span(a, b, 0)?;
        }
        a = b;
    }
    Some(coder.out)
}

/// Ticks a profile block runs past a switch before a polynomial block
/// takes a long no-jerk phase over, and stops before the next
/// ([`code_joint`]).
const TAIL_MARGIN: u32 = 2;
/// Shortest no-jerk phase a polynomial block takes over.
const MIN_TAIL: u32 = 16;

/// The ticks `(c1, c2)` of the longest no-jerk phase within ticks
/// `a .. b`, each end [`TAIL_MARGIN`] inside it (whole ticks; `a` and `b`
/// where the phase runs past them), if it spans [`MIN_TAIL`] ticks or more.
fn longest_still(det: &Detected, a: u32, b: u32) -> Option<(u32, u32)> {
    let ph = &det.phases;
    let (fa, fb) = (f64::from(a), f64::from(b));
    let mut best: Option<(u32, u32)> = None;
    for (i, &(s, v)) in ph.iter().enumerate() {
        let e = ph.get(i + 1).map_or(f64::INFINITY, |p| p.0);
        if v != 0.0 || e <= fa || s >= fb {
            continue;
        }
        let c1 = if s <= fa {
            a
        } else {
            crate::math::floor(s) as u32 + 1 + TAIL_MARGIN
        };
        let c2 = if e >= fb {
            b
        } else {
            (crate::math::floor(e) as u32).saturating_sub(TAIL_MARGIN)
        };
        if c2 >= c1 + MIN_TAIL && best.is_none_or(|(x, y)| c2 - c1 > y - x) {
            best = Some((c1, c2));
        }
    }
    best
}

/// A block of profile `pb`.
fn profile_block_of(pb: ProfileBlock) -> Block {
    Block {
        profile: Some(pb),
        ..Block::default()
    }
}

/// Joint samples `q` over ticks `a ..= b` as one profile block from
/// `state` (the jerk the joint holds: `held`), checked at every sample
/// with the joint's arithmetic: the block, its end state and the jerk
/// the joint holds after it.
fn profile_block(
    det: &Detected,
    q: &[f64],
    t: &[f64],
    (state, held): (State, Option<f32>),
    (a, b): (u32, u32),
    cfg: &StreamConfig,
    p: &EncoderParams,
) -> Option<(ProfileBlock, State, f32)> {
    let tick = cfg.tick();
    let ticks = b - a;
    let span = (t[0] + f64::from(a) * tick, f64::from(ticks) * tick);
    // This block's J: its phases' (they share one, `cuts`), or the one
    // held where it has no jerk at all.
    let jerk32 = match det.magnitude(f64::from(a), f64::from(b))? {
        Some(m) => m as f32,
        None => held.unwrap_or(1.0e-9),
    };
    let new_jerk = held != Some(jerk32);
    // The fit's own f64 error aims below 0.7 tol; where the joint's
    // arithmetic still misses tol on a sample, tighter.
    let mut target = 0.7 * p.tol;
    loop {
        let pb = fit_block(det, jerk32, q, state, a, b, new_jerk, tick, target)?;
        let seg = profile_segment(cfg, &pb, held, ticks, span, state).ok()?;
        // Prepared once ([`crate::poly::Segment::pos_at`] bit for bit).
        let prep = crate::poly32::Prepared::new(&seg);
        let ok = (a as usize..=b as usize).all(|k| {
            let tau = crate::poly32::tau(t[k] - seg.t0, prep.dur32());
            crate::math::abs(prep.pos(tau) - q[k]) <= p.tol
        });
        if ok {
            return Some((pb, seg.end_state(), jerk32));
        }
        if target < 0.05 * p.tol {
            return None;
        }
        target *= 0.5;
    }
}

/// One joint's blocks as [`code_joint`] codes them, in order.
struct Coder<'a> {
    det: &'a Detected,
    q: &'a [f64],
    t: &'a [f64],
    cfg: &'a StreamConfig,
    p: &'a EncoderParams,
    tail: PolyTail<'a>,
    out: Vec<(u32, Block)>,
    /// The state the joint decodes at the end of the last block.
    state: State,
    /// The jerk the joint holds (its last profile block's).
    held: Option<f32>,
}

impl Coder<'_> {
    /// Ticks `a ..= b` as one profile block; where that misses tol, the
    /// span's longest no-jerk phase as a polynomial block and the parts
    /// before and after it the same way (at most [`MAX_SPLITS`] deep).
    /// The phases' switch times, rounded to 1/8192 tick, leave an
    /// acceleration error that grows quadratically over a long phase after
    /// them (a cruise between two ramps); a polynomial block's end terms
    /// take the state back onto the data.
    fn span(&mut self, a: u32, b: u32, depth: u32) -> Option<()> {
        let (det, q, t, cfg, p) = (self.det, self.q, self.t, self.cfg, self.p);
        if let Some((pb, end, jerk)) =
            profile_block(det, q, t, (self.state, self.held), (a, b), cfg, p)
        {
            self.held = Some(jerk);
            self.state = end;
            self.out.push((b - a, profile_block_of(pb)));
            return Some(());
        }
        let Some((c1, c2)) = longest_still(det, a, b).filter(|_| depth < MAX_SPLITS) else {
            // No no-jerk phase to give away: polynomial blocks. (A state
            // a polynomial block left, its end terms rounded to its own
            // span's scale, can be off by more than a profile block
            // absorbs; a rest, where the data is a constant, ends that.)
            return self.poly(a, b, 0);
        };
        if c1 > a {
            self.span(a, c1, depth + 1)?;
        }
        let (blk, end) = self.tail.block(q, (c1, c2), self.state)?;
        self.out.push((c2 - c1, blk));
        self.state = end;
        if c2 < b {
            self.span(c2, b, depth + 1)?;
        }
        Some(())
    }

    /// Ticks `a ..= b` as a polynomial block; where none passes, as two
    /// halves the same way (at most [`POLY_SPLITS`] deep).
    fn poly(&mut self, a: u32, b: u32, depth: u32) -> Option<()> {
        if let Some((blk, end)) = self.tail.block(self.q, (a, b), self.state) {
            self.out.push((b - a, blk));
            self.state = end;
            return Some(());
        }
        if depth >= POLY_SPLITS || b - a < 2 {
            return None;
        }
        let mid = a + (b - a) / 2;
        self.poly(a, mid, depth + 1)?;
        self.poly(mid, b, depth + 1)
    }
}

/// How deep [`Coder::span`] splits a block.
const MAX_SPLITS: u32 = 4;

/// How deep [`Coder::poly`] halves a span (a 4,096-tick block into
/// 64-tick ones at most).
const POLY_SPLITS: u32 = 6;

/// The polynomial blocks of a profile stream ([`code_joint`]): the
/// encoder's own block fit on the stream's C2 configuration.
struct PolyTail<'a> {
    fitter: super::fit::Fitter<'a>,
    cfg: StreamConfig,
    t0: f64,
}

impl<'a> PolyTail<'a> {
    fn new(cfg: &StreamConfig, p: &EncoderParams, t: &'a [f64]) -> Self {
        let p = EncoderParams {
            max_bubbles: p.max_bubbles.min(crate::stream::NARROW_BUBBLES),
            atoms: None,
            ..*p
        };
        let mut fitter = super::fit::Fitter::new(*cfg, &p, t, Default::default());
        fitter.window_hi = t.len();
        fitter.try_warps = false;
        Self {
            fitter,
            cfg: *cfg,
            t0: t[0],
        }
    }

    /// The cheapest block over ticks `a ..= b` from `start`, and its end
    /// state.
    fn block(&mut self, q: &[f64], (a, b): (u32, u32), start: State) -> Option<(Block, State)> {
        let tick = self.cfg.tick();
        let iv = super::fit::Interval {
            lo: a as usize,
            hi: (b as usize + 1).min(q.len()),
            t0: self.t0 + f64::from(a) * tick,
            dur: f64::from(b - a) * tick,
            start,
        };
        let c = self.fitter.best_block(q, iv)?;
        Some((c.block, c.end))
    }
}

/// Block ends \[ticks\] for joint `j`: a short first block (every joint is
/// in the first row), then the furthest middle of a no-jerk phase of 16
/// ticks or more (a rest or a cruise) plus `j` (so that joints moving
/// together do not share rows) within [`BLOCK_PHASES`] phases and
/// `max_span` ticks; where there is none, as far as [`MAX_PHASES`] and
/// `max_span` allow; the last at `last`. Each unknown phase, widened by
/// [`UNKNOWN_MARGIN`] ticks, is a span of its own, marked `true`
/// (polynomial blocks code it).
fn cuts(det: &Detected, last: u32, j: u32, max_span: u32) -> Option<Vec<(u32, bool)>> {
    let ph = &det.phases;
    let first = (4 + j).min(last);
    // The unknown phases as whole-tick spans, merged where they touch.
    let mut unknown: Vec<(u32, u32)> = Vec::new();
    for (i, &(s, v)) in ph.iter().enumerate() {
        if !v.is_nan() {
            continue;
        }
        let e = ph.get(i + 1).map_or(f64::from(last), |p| p.0);
        let lo = (crate::math::floor(s) as u32)
            .saturating_sub(UNKNOWN_MARGIN)
            .max(first);
        let hi = (crate::math::floor(e) as u32 + 1 + UNKNOWN_MARGIN).min(last);
        match unknown.last_mut() {
            Some(u) if lo <= u.1 => u.1 = u.1.max(hi),
            _ if hi > lo => unknown.push((lo, hi)),
            _ => return None,
        }
    }
    let mut unknown = unknown.into_iter().peekable();
    // The middle of every no-jerk phase of 16 ticks or more (a rest or a
    // cruise: the state there is smooth), plus j.
    let mut rests: Vec<u32> = Vec::new();
    for (i, &(s, l)) in ph.iter().enumerate() {
        let end = ph.get(i + 1).map_or(f64::from(last), |p| p.0);
        if l == 0.0 && end - s >= 16.0 {
            let mid = crate::math::floor((s + end) / 2.0) as u32 + j;
            if (mid as f64) < end && mid < last {
                rests.push(mid);
            }
        }
    }
    let mut cuts = alloc::vec![(first, false)];
    let mut a = first;
    let phases_in = |a: u32, b: u32| {
        ph.iter()
            .enumerate()
            .filter(|&(i, &(s, _))| {
                let end = ph.get(i + 1).map_or(f64::INFINITY, |p| p.0);
                end > f64::from(a) && s < f64::from(b)
            })
            .count()
    };
    while a < last {
        // Profile blocks end where the next unknown span starts.
        let limit = match unknown.peek() {
            Some(&(lo, hi)) if lo <= a => {
                cuts.push((hi, true));
                a = hi;
                unknown.next();
                continue;
            }
            Some(&(lo, _)) => lo,
            None => last,
        };
        let mut b = rests
            .iter()
            .copied()
            .filter(|&r| {
                r > a
                    && r <= limit
                    && r - a <= max_span
                    && phases_in(a, r) <= BLOCK_PHASES
                    && det.magnitude(f64::from(a), f64::from(r)).is_some()
            })
            .max()
            .unwrap_or(0);
        if b == 0 {
            // No rest in reach (or none left): as far as the span and
            // phase limits allow, the last block to the last sample.
            b = (a + max_span).min(limit);
            while b > a + 1
                && (phases_in(a, b) > MAX_PHASES
                    || det.magnitude(f64::from(a), f64::from(b)).is_none())
            {
                b -= 1;
            }
        }
        if b <= a {
            return None;
        }
        cuts.push((b, false));
        a = b;
    }
    Some(cuts)
}

/// Ticks an unknown phase's polynomial span reaches into the known phases
/// on either side ([`cuts`]): samples on their cubics pin the state the
/// next profile block starts from.
const UNKNOWN_MARGIN: u32 = 16;

/// Block `a .. b`'s phases from `state` at the coarsest resolution whose
/// largest error is within `target`: the detected switches inside it
/// refined by Gauss–Newton (the position is `p₀ + v₀x + a₀x²/2 +
/// d₀Jx³/6 + Σᵢ ΔJᵢ (x − κᵢ)₊³/6`, linear in nothing but smooth in each
/// κᵢ) against the block's samples and those after it up to the next
/// switch (which its end state runs into; [`NEAR`], [`FAR_STRIDE`]), rounded to 1/[`PHASE_UNIT`](crate::poly::PHASE_UNIT)
/// tick one at a time with the later ones refitted, then moved a unit at a
/// time while the largest error falls.
#[allow(clippy::too_many_arguments)]
fn fit_block(
    det: &Detected,
    jerk32: f32,
    q: &[f64],
    state: State,
    a: u32,
    b: u32,
    new_jerk: bool,
    tick: f64,
    target: f64,
) -> Option<ProfileBlock> {
    let ph = &det.phases;
    let (af, bf) = (f64::from(a), f64::from(b));
    // The phase active at a, the switches inside (a, b) (`n` phases, the
    // block's), then those after it up to LOOKAHEAD ticks (the next
    // blocks': fitted too, not coded, so that this block's end state is
    // one the next can continue from).
    let i0 = ph.iter().rposition(|&(s, _)| s <= af)?;
    let jerk = f64::from(jerk32);
    // The block's phases run on ±`jerk32`; the later ones on the jerk
    // detected for them.
    let sign = |v: f64| -> i8 {
        if v > 0.0 {
            1
        } else if v < 0.0 {
            -1
        } else {
            0
        }
    };
    let mut dir = [0i8; MAX_PHASES];
    let mut jv = [0f64; ALL];
    let mut kap = [0f64; ALL];
    dir[0] = sign(ph[i0].1);
    jv[0] = f64::from(dir[0]) * jerk;
    let mut n = 1;
    for &(s, v) in &ph[i0 + 1..] {
        if s >= bf {
            break;
        }
        if n == MAX_PHASES {
            return None;
        }
        kap[n] = s - af;
        dir[n] = sign(v);
        jv[n] = f64::from(dir[n]) * jerk;
        n += 1;
    }
    let mut tot = n;
    for &(s, v) in &ph[i0 + n..] {
        // (An unknown phase ends what the fit can answer for.)
        if s >= bf + LOOKAHEAD || tot == ALL || v.is_nan() {
            break;
        }
        kap[tot] = s - af;
        jv[tot] = v;
        tot += 1;
    }
    let span = bf - af;
    // Which switches the fit refines (not those placed by construction).
    let free: [bool; ALL] = core::array::from_fn(|i| i < tot && !det.fixed[i0 + i]);
    // The samples the fit answers for: the block's, and those after it up
    // to the first switch it leaves out (or LOOKAHEAD ticks).
    let stop = ph.get(i0 + tot).map_or(f64::INFINITY, |p| p.0);
    let end = (crate::math::floor(stop.min(bf + LOOKAHEAD)) as usize)
        .min(q.len() - 1)
        .max(b as usize);
    let xs = a as usize..=end;
    // The samples the fit answers for: every one up to NEAR ticks past the
    // block, then every FAR_STRIDE-th.
    let far = (b as usize + NEAR).min(end);
    let samples = move |from: usize| {
        (from..=far).chain(
            (far + FAR_STRIDE..=end)
                .step_by(FAR_STRIDE)
                .filter(move |&k| k >= from),
        )
    };
    let (v0, a0) = (state.v * tick, state.a * tick * tick);
    let dj: [f64; ALL] = core::array::from_fn(|i| {
        if i == 0 || i >= tot {
            0.0
        } else {
            jv[i] - jv[i - 1]
        }
    });
    let model = |kap: &[f64; ALL], x: f64| -> f64 {
        let mut d = x * (v0 + x * (0.5 * a0 + x * jv[0] / 6.0));
        for i in 1..tot {
            let y = x - kap[i];
            if y > 0.0 {
                d += dj[i] * y * y * y / 6.0;
            }
        }
        state.p + d
    };
    // Gauss–Newton on κ[from..tot] (from ≥ 1: κ[0] is the block's start).
    let refine = |kap: &mut [f64; ALL], from: usize, iters: usize| {
        let m = tot - from;
        if m == 0 {
            return;
        }
        for _ in 0..iters {
            let mut g = [[0.0f64; ALL]; ALL];
            let mut h = [0.0f64; ALL];
            // No switch being fitted lies before the samples up to the
            // earliest of them: their terms are all exact zeros, so the
            // sums start after it (the same sums bit for bit).
            let first = kap[from..tot].iter().fold(f64::INFINITY, |m, &k| m.min(k));
            let skip = if first >= 0.0 {
                (crate::math::floor(first) as usize).saturating_add(1)
            } else {
                0
            };
            for k in samples((*xs.start()).saturating_add(skip)) {
                let x = (k - a as usize) as f64;
                // The model at x (`model`'s operations in its order) and,
                // in the same pass, the Jacobian: only switches before x
                // move the model at x; the other terms of the sums are
                // exact zeros, which change no sum, so they are skipped
                // (the same sums bit for bit).
                let mut d = x * (v0 + x * (0.5 * a0 + x * jv[0] / 6.0));
                let mut jac = [0.0f64; ALL];
                let mut act = [0usize; ALL];
                let mut na = 0;
                for i in 1..tot {
                    let y = x - kap[i];
                    if y > 0.0 {
                        d += dj[i] * y * y * y / 6.0;
                        if i >= from && free[i] {
                            jac[i - from] = -dj[i] * y * y / 2.0;
                            act[na] = i - from;
                            na += 1;
                        }
                    }
                }
                let r = (state.p + d) - q[k];
                let act = &act[..na];
                if act.last().is_some_and(|&l| l + 1 == na) {
                    // The active switches are the first `na` (switches in
                    // time order): the same updates by direct index, which
                    // vectorise.
                    for u in 0..na {
                        h[u] -= jac[u] * r;
                        let (ju, gu) = (jac[u], &mut g[u][..=u]);
                        for (gw, &jw) in gu.iter_mut().zip(&jac[..=u]) {
                            *gw += ju * jw;
                        }
                    }
                } else {
                    for (ai, &u) in act.iter().enumerate() {
                        h[u] -= jac[u] * r;
                        for &w in &act[..=ai] {
                            g[u][w] += jac[u] * jac[w];
                        }
                    }
                }
            }
            for (u, row) in g.iter_mut().enumerate().take(m) {
                row[u] += row[u] * 1e-9 + 1e-300;
            }
            if !crate::linalg::cholesky_solve(&mut g, &mut h, m) {
                return;
            }
            for u in 0..m {
                let i = from + u;
                let (lo, hi) = if i < n {
                    (0.0, span)
                } else {
                    (span, f64::INFINITY)
                };
                kap[i] = (kap[i] + h[u].clamp(-2.0, 2.0)).clamp(lo, hi);
            }
        }
    };
    refine(&mut kap, 1, 6);
    let fitted = kap;
    // Each resolution from the coarsest: rounded one switch at a time, the
    // later ones refitted, then polished; the first within `target` wins
    // (or the closest).
    let mut chosen: Option<(f64, ProfileBlock)> = None;
    for res in 0..=MAX_PROFILE_RES {
        let mut kap = fitted;
        let per_tick = 64i64 << res;
        let unit = per_tick as f64;
        let span_units = i64::from(b - a) * per_tick;
        let mut at = [0i64; MAX_PHASES];
        for i in 1..n {
            at[i] = (crate::math::round(kap[i] * unit) as i64).clamp(at[i - 1] + 1, span_units - 1);
            kap[i] = at[i] as f64 / unit;
            refine(&mut kap, i + 1, 2);
        }
        if n > 1 && at[n - 1] >= span_units {
            continue;
        }
        // The largest error of switches `at` and a sample where it lies,
        // or `None` as soon as a sample's error reaches `below`; the
        // sample `hint` first (where the best so far has its largest
        // error: a move that does not lower it is refused there). The
        // maximum does not depend on the order.
        let err = |at: &[i64; MAX_PHASES], below: f64, hint: usize| -> Option<(f64, usize)> {
            let mut kap = kap;
            for i in 1..n {
                kap[i] = at[i] as f64 / unit;
            }
            let e = |k: usize| crate::math::abs(model(&kap, (k - a as usize) as f64) - q[k]);
            let mut w = (0.0f64, hint);
            for k in core::iter::once(hint).chain(samples(a as usize).filter(|&k| k != hint)) {
                let ek = e(k);
                if ek >= below {
                    return None;
                }
                if ek > w.0 {
                    w = (ek, k);
                }
            }
            Some(w)
        };
        // (No error reaches NaN: the first call gives the maximum.)
        let (mut best, mut worst) = err(&at, f64::NAN, a as usize).unwrap_or((f64::NAN, 0));
        for _ in 0..4 {
            let mut improved = false;
            for i in 1..n {
                for step in [1i64, -1, 2, -2] {
                    let mut t = at;
                    t[i] += step;
                    let lo = t[i - 1] + 1;
                    let hi = if i + 1 < n {
                        t[i + 1] - 1
                    } else {
                        span_units - 1
                    };
                    if t[i] < lo || t[i] > hi {
                        continue;
                    }
                    if let Some((e, k)) = err(&t, best, worst) {
                        (best, worst) = (e, k);
                        at = t;
                        improved = true;
                    }
                }
            }
            if !improved {
                break;
            }
        }
        let mut len = [0u32; MAX_PHASES];
        for i in 0..n - 1 {
            len[i] = u32::try_from(at[i + 1] - at[i]).ok()?;
        }
        let k = (0..16u32)
            .min_by_key(|&k| {
                len[..n - 1]
                    .iter()
                    .map(|&l| crate::bits::eg_len(u64::from(l - 1), k))
                    .sum::<u32>()
            })
            .unwrap_or(0) as u8;
        let pb = ProfileBlock {
            jerk: new_jerk.then_some(jerk32.to_bits()),
            n: n as u8,
            dir,
            len,
            k,
            res,
        };
        if chosen.as_ref().is_none_or(|(e, _)| best < *e) {
            chosen = Some((best, pb));
        }
        if best <= target || n == 1 {
            break;
        }
    }
    chosen.map(|(_, pb)| pb)
}

/// The rows the joints' blocks make (the schedule decides the members), or
/// `None` if a row would exceed its bits.
fn assemble(cfg: &StreamConfig, blocks: &[Vec<(u32, Block)>]) -> Option<Vec<Row>> {
    let joints = blocks.len();
    let mut sched = Schedule::new(cfg.joints);
    let mut next = alloc::vec![0usize; joints];
    let mut rows = Vec::new();
    loop {
        let members = sched.members();
        if (0..joints).all(|j| next[j] >= blocks[j].len()) {
            break;
        }
        let mut row = Row {
            members,
            ..Row::default()
        };
        for j in crate::stream::member_iter(members, cfg.joints) {
            let (ticks, blk) = *blocks[j].get(next[j])?;
            row.ticks[j] = ticks;
            row.blocks[j] = blk;
            next[j] += 1;
        }
        let limit = if rows.is_empty() {
            MAX_ROW_BITS
        } else {
            ROW_BITS
        };
        if row.bit_len(cfg) > limit {
            return None;
        }
        sched.advance(&row);
        rows.push(row);
    }
    Some(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encoder::play;

    /// The jobs come back in the order of [`Job`] (the joints in theirs,
    /// the job beside them last) however they were handed out and on however
    /// many threads, and one failed joint fails them all.
    #[test]
    fn jobs_come_back_in_job_order_and_one_failure_fails_all() {
        let order = [Job::Joint(2), Job::Beside, Job::Joint(0), Job::Joint(1)];
        for threads in [1, 2, 3, 8] {
            let done = each_job(&order, threads, Some).unwrap();
            assert_eq!(
                done,
                [Job::Joint(0), Job::Joint(1), Job::Joint(2), Job::Beside],
                "{threads} threads"
            );
            let failed = each_job(&order, threads, |j| (j != Job::Joint(1)).then_some(j));
            assert!(failed.is_none(), "{threads} threads");
        }
    }

    /// A motion of pieces (jerk \[rad/s³\], snap \[rad/s⁴\], duration
    /// \[s\]) from rest at `q0`, brought back to rest (acceleration to 0 at
    /// jerk `jf`, then a pair of 0.15 s jerk phases), sampled exactly every
    /// millisecond with 0.3 s of rest at each end.
    fn motion(q0: f64, pieces: &[(f64, f64, f64)], jf: f64) -> (Vec<f64>, Vec<f64>) {
        let mut all = alloc::vec![(0.0, 0.0, 0.3)];
        all.extend_from_slice(pieces);
        // The state after the pieces.
        let (mut v, mut a) = (0.0f64, 0.0f64);
        for &(j, s, d) in pieces {
            v += a * d + j * d * d / 2.0 + s * d * d * d / 6.0;
            a += j * d + s * d * d / 2.0;
        }
        if a != 0.0 {
            let j = -a.signum() * jf;
            let d = a.abs() / jf;
            v += a * d + j * d * d / 2.0;
            all.push((j, 0.0, d));
        }
        let t3 = 0.15;
        let j3 = -v / (t3 * t3);
        all.push((j3, 0.0, t3));
        all.push((-j3, 0.0, t3));
        all.push((0.0, 0.0, 0.3));
        let total: f64 = all.iter().map(|p| p.2).sum();
        let n = (total * 1000.0) as usize;
        let t: Vec<f64> = (0..n).map(|k| k as f64 * 1e-3).collect();
        let (mut p, mut v, mut a, mut t0) = (q0, 0.0f64, 0.0f64, 0.0f64);
        let mut q = Vec::with_capacity(n);
        let mut i = 0;
        for &x in &t {
            while i + 1 < all.len() && x > t0 + all[i].2 {
                let (j, s, d) = all[i];
                p += v * d + a * d * d / 2.0 + j * d * d * d / 6.0 + s * d * d * d * d / 24.0;
                v += a * d + j * d * d / 2.0 + s * d * d * d / 6.0;
                a += j * d + s * d * d / 2.0;
                t0 += d;
                i += 1;
            }
            let (j, s, _) = all[i];
            let u = x - t0;
            q.push(p + v * u + a * u * u / 2.0 + j * u * u * u / 6.0 + s * u * u * u * u / 24.0);
        }
        (t, q)
    }

    /// The profile stream of one joint's motion at `tol`, checked as the
    /// joint plays it at every sample; its polynomial blocks, and whether
    /// it had no unknown phase.
    fn coded(t: Vec<f64>, q: Vec<f64>, tol: f64) -> (usize, bool) {
        let traj = Trajectory::new(t, alloc::vec![q]).unwrap();
        let p = EncoderParams {
            tol,
            ..Default::default()
        };
        let Profiled { enc: e, exact } = encode(&traj, &p).expect("no profile stream");
        assert!(e.start.config.profiles);
        let played = play(&e.start, &e.rows, e.t0, traj.times());
        for (k, (x, y)) in traj.joint(0).iter().zip(&played[0]).enumerate() {
            assert!((x - y).abs() <= tol, "sample {k}: {:e}", (x - y).abs());
        }
        let poly = e
            .rows
            .iter()
            .filter(|r| r.members & 1 != 0 && r.blocks[0].profile.is_none())
            .count();
        (poly, exact)
    }

    #[test]
    fn a_switch_between_two_moves_jerks_moves_to_a_whole_tick() {
        // +100 rad/s³ straight into −150 rad/s³ (no no-jerk phase between),
        // then −37 rad/s³: a block across a switch would have two jerks;
        // the remnants ([`remnants`]) let blocks end on whole ticks there,
        // and the stream is profile blocks only.
        let (t, q) = motion(
            0.3,
            &[(100.0, 0.0, 0.1003), (-150.0, 0.0, 0.1003 / 1.5)],
            80.0,
        );
        let det = detect(&q).unwrap();
        let mags: Vec<f64> = det.phases.iter().map(|p| p.1.abs()).collect();
        assert!(mags.iter().any(|&m| (m - 0.1e-6).abs() < 1e-9), "{mags:?}");
        assert!(mags.iter().any(|&m| (m - 0.15e-6).abs() < 1e-9), "{mags:?}");
        assert!(det.fixed.iter().any(|&f| f));
        for tol in [1e-4, 1e-5] {
            assert_eq!(coded(t.clone(), q.clone(), tol), (0, true));
        }
    }

    #[test]
    fn a_transition_no_switch_explains_is_coded_by_polynomial_blocks() {
        // The jerk ramps from +100 rad/s³ to 0 over 12 ms (a blend, not a
        // switch): detection marks it unknown rather than failing the joint.
        let (t, q) = motion(
            -0.2,
            &[
                (100.0, 0.0, 0.1003),
                (100.0, -100.0 / 0.012, 0.012),
                (0.0, 0.0, 0.2),
            ],
            100.0,
        );
        let det = detect(&q).unwrap();
        assert_eq!(det.phases.iter().filter(|p| p.1.is_nan()).count(), 1);
        for tol in [1e-4, 1e-5] {
            let (poly, exact) = coded(t.clone(), q.clone(), tol);
            assert!(poly >= 1 && !exact);
        }
    }

    #[test]
    fn a_joint_with_transitions_everywhere_is_no_profile() {
        // A smooth motion has no jerk levels: its "transitions" exhaust
        // the unknown phases' allowance.
        let q: Vec<f64> = (0..3000)
            .map(|k| (k as f64 * 2e-3).sin() + 0.3 * (k as f64 * 5e-3).cos())
            .collect();
        assert!(detect(&q).is_none());
    }
}
