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
//! over the same interval shares its basis values, Gram matrix and the
//! matrix's Cholesky factor. Where
//! every joint is a jerk-limited S-curve (piecewise cubic with one jerk
//! magnitude), `profile` codes it as jerk profiles too, and [`encode`]
//! keeps that stream where it is shorter; where it takes at most
//! [`DECISIVE`] of the fast search's bits, the polynomial searches are not
//! run.
//!
//! **Delay.** A segment never spans more than `max_ticks` ticks, and the
//! search at a knot looks at no sample beyond it: [`OnlineEncoder`] emits each
//! row at most `max_ticks` ticks of input after the row's start, and produces
//! the same rows as [`encode`] with the same [`Spans`] choice.
//!
//! **Where things are.** [`params`](EncoderParams): the parameters, their
//! checks and the errors; `design`: what every joint's fit over one
//! interval shares (basis values, Gram matrix, end pull); `fit`: one
//! joint's cheapest passing block over one interval (solve, quantise,
//! check); `predictors`: joints that move as sums of others; `session`:
//! the state between rows and the shared-knot row search; `search/`: the
//! other searches (per-joint spans, fast, time laws with lead-ins);
//! `lawfit`: the law a row's joints share; `online`: the bounded-delay
//! driver; `profile`: jerk-profile streams; `variants`: the full search's
//! whole-trajectory searches, the bound that stops those that cannot win,
//! and the pick. Every polynomial search ends
//! in `fit`, so every emitted block has passed the same check; a profile
//! stream is checked at every sample with the joint's arithmetic too.

mod design;
mod fit;
mod lawfit;
mod online;
mod params;
mod predictors;
mod profile;
mod search;
mod session;
mod variants;

pub use online::OnlineEncoder;
pub use params::{
    Effort, EncodeError, EncoderParams, Spans, DEFAULT_LOOKAHEAD, DEFAULT_MAX_BUBBLES,
    END_PULL_SQRT, SMOOTH_MAX_TICKS,
};

use crate::poly::{Segment, State};
use crate::poly32::Prepared;
use crate::stream::{member_iter, LearnedAtoms, Row, Schedule, StartRecord, MAX_JOINTS};
use crate::trajectory::Trajectory;
use alloc::vec::Vec;
use variants::{pick, run_variant, run_with, variants, Bound, Searched, Variant};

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
        // Each segment prepared once ([`Segment::eval`]'s position, bit
        // for bit).
        let mut i = 0;
        let mut prep = Prepared::new(&per[j][0]);
        for &t in times {
            if i + 1 < per[j].len() && t > per[j][i].t0 + per[j][i].dur + 1e-9 {
                while i + 1 < per[j].len() && t > per[j][i].t0 + per[j][i].dur + 1e-9 {
                    i += 1;
                }
                prep = Prepared::new(&per[j][i]);
            }
            let tau = crate::poly32::tau_clamped(t - per[j][i].t0, prep.dur32());
            out[j].push(prep.pos(tau));
        }
    }
    out
}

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
///
/// The jerk-profile search runs first; a search whose rows already cost
/// more than the shortest stream finished so far stops (it could not have
/// been kept: the stream is the same as with every search run to its end;
/// see `variants`). Where the profile stream takes at most [`DECISIVE`] of
/// the fast search's bits, it is sent without the polynomial searches.
pub fn encode(traj: &Trajectory, p: &EncoderParams) -> Result<Encoded, EncodeError> {
    let p = &smooth_params(traj, p);
    if p.effort == Effort::Fast {
        return encode_fast(traj, p);
    }
    let variants = variants(traj, p)?;
    // The profile stream first: where there is one it is often the
    // shortest, and its bits stop the searches that cannot beat it.
    let bound = Bound::new();
    let profile = profile::encode(traj, p);
    if let Some(pr) = &profile {
        if decisive(traj, p, pr) {
            return Ok(profile.expect("checked").enc);
        }
        bound.offer(&pr.enc);
    }
    let profile = profile.map(|pr| pr.enc);
    let results: Vec<_> = variants
        .iter()
        .map(|&v| run_variant(traj, p, v, &bound))
        .collect();
    shorter(profile, pick(results))
}

/// The share of the fast search's stream bits at or under which a jerk
/// profile stream is sent without the polynomial searches ([`encode`], [`encode_parallel`]).
///
/// Measured (`mdlg encode --json`, stream bits, 2026-12-24), on the files
/// whose data are jerk-limited throughout, 88 runs: `mdlg gen ptp` 5 s
/// seeds 1–9 and the five Ruckig files of `assets/weak` at 1e-3, 3e-4,
/// 1e-4, 3e-5 and 1e-5 rad, and 60 s seeds 1–2 at the last four. The best
/// polynomial stream (shared or per-joint spans) takes **0.680**–0.976 of
/// the fast search's bits (its least on `ptp` seed 7 at 1e-5), so a
/// profile stream at most 0.69 of the fast search's is at most 1.015 × the
/// best polynomial one on every file measured, and the polynomial
/// searches are not run. In fact the profile stream was the shorter in
/// every run where it took at most 0.854 of the fast search's bits (it
/// takes 0.43–1.28), so on these runs the rule changes no stream. It was
/// 0.6 until then: of the 88 runs, 39 skip the polynomial searches now
/// where 28 did (`ptp` seeds 1–2, the 60 s files and two Ruckig S-curves
/// at 1e-4, 1.2–1.5 s each before on the 5 s files; five `ptp` files at
/// 3e-5). Elsewhere the fast search can send
/// three times the best stream's bits (time laws on the paper's circles),
/// which is why data with acceleration jumps (an unknown phase) never
/// qualify.
pub const DECISIVE: f64 = 0.69;

/// Whether the profile stream `pr` is sent without the polynomial
/// searches: its data jerk-limited throughout (no unknown phase: data
/// with acceleration jumps can suit a time law, which the fast search does
/// not try) and its bits at most [`DECISIVE`] of the fast search's (which
/// costs about a hundredth of the full search).
fn decisive(traj: &Trajectory, p: &EncoderParams, pr: &profile::Profiled) -> bool {
    pr.exact && decides(pr, fast_bits(traj, p))
}

/// [`decisive`] with the fast search's bits given.
fn decides(pr: &profile::Profiled, fast: Option<u64>) -> bool {
    pr.exact && fast.is_some_and(|f| pr.enc.bits() as f64 <= DECISIVE * f as f64)
}

/// The fast search's stream bits (`None` where its chain of rows fails).
fn fast_bits(traj: &Trajectory, p: &EncoderParams) -> Option<u64> {
    let fast = EncoderParams {
        effort: Effort::Fast,
        ..*p
    };
    let v = Variant {
        spans: p.spans,
        warps: false,
        moving: p.start_velocity,
        long: false,
    };
    match run_with(traj, &fast, v, true, &Bound::new()) {
        Ok(Searched::Stream(f)) => Some(f.bits()),
        _ => None,
    }
}

/// The profile stream where there is one and it is shorter than `best`.
fn shorter(
    profile: Option<Encoded>,
    best: Result<Encoded, EncodeError>,
) -> Result<Encoded, EncodeError> {
    match (profile, best) {
        (Some(e), Ok(b)) if e.bits() < b.bits() => Ok(e),
        (Some(e), Err(_)) => Ok(e),
        (_, best) => best,
    }
}

/// [`encode`] with its searches run on up to `threads` threads (std): the
/// same stream, bit for bit, whatever `threads` is (each search is
/// deterministic, a search stops only where it cannot win, and the
/// shortest is picked in the same order), in about half the time on two
/// cores when the searches cost alike.
#[cfg(feature = "std")]
pub fn encode_parallel(
    traj: &Trajectory,
    p: &EncoderParams,
    threads: usize,
) -> Result<Encoded, EncodeError> {
    use core::sync::atomic::{AtomicUsize, Ordering};
    if p.effort == Effort::Fast || threads <= 1 {
        return encode(traj, p);
    }
    let p = &smooth_params(traj, p);
    let variants = variants(traj, p)?;
    // The jerk-profile search first, its joints on the threads (and, where
    // its data are jerk-limited throughout, the fast search as one job
    // more, which [`decisive`] compares it with): where it decides the
    // stream, nothing else runs, and its bits bound the searches from
    // their first row.
    let bound = Bound::new();
    let (profile, fast) = match profile::encode_on(traj, p, threads, Some(|| fast_bits(traj, p))) {
        Some((pr, fast)) => (Some(pr), fast.flatten()),
        None => (None, None),
    };
    if let Some(pr) = &profile {
        if decides(pr, fast) {
            return Ok(profile.expect("checked").enc);
        }
        bound.offer(&pr.enc);
    }
    let profile = profile.map(|pr| pr.enc);
    let next = AtomicUsize::new(0);
    let mut done: Vec<(usize, variants::VariantResult)> = std::thread::scope(|sc| {
        let workers: Vec<_> = (0..threads.min(variants.len()))
            .map(|_| {
                sc.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(&v) = variants.get(i) else {
                            return mine;
                        };
                        mine.push((i, run_variant(traj, p, v, &bound)));
                    }
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|h| h.join().expect("an encoder search panicked"))
            .collect()
    });
    done.sort_by_key(|(i, _)| *i);
    shorter(profile, pick(done.into_iter().map(|(_, r)| r).collect()))
}

/// `p` with [`EncoderParams::smooth_segments`] applied: the long-segment
/// limits where `traj` has no phase structure, that is no switch point
/// (no tick where the third difference of the positions stands out) and
/// no rest (no [`REST_SAMPLES`] consecutive samples at which every joint
/// moves by less than tol/1000: a planner's stop between moves, which a
/// long high-degree segment would smear over).
fn smooth_params(traj: &Trajectory, p: &EncoderParams) -> EncoderParams {
    let lifted = EncoderParams {
        max_bubbles: crate::poly::MAX_BUBBLES,
        max_ticks: p.max_ticks.max(params::SMOOTH_MAX_TICKS),
        ..*p
    };
    let n = traj.len();
    if !p.smooth_segments || n < 6 {
        return *p;
    }
    let still = p.tol * 1e-3;
    let mut run = 0;
    for k in 1..n {
        let moves = traj
            .columns()
            .iter()
            .any(|c| crate::math::abs(c[k] - c[k - 1]) > still);
        run = if moves { 0 } else { run + 1 };
        if run >= REST_SAMPLES {
            return *p;
        }
    }
    let cols: Vec<&[f64]> = traj.columns().iter().map(|c| &c[..]).collect();
    let t = traj.times();
    let tick = (t[n - 1] - t[0]) / (n - 1) as f64;
    if !session::kink_ticks(t, &cols, t[0], tick).is_empty() {
        return *p;
    }
    lifted
}

/// Consecutive still samples that make a rest ([`smooth_params`]).
const REST_SAMPLES: usize = 10;

/// The fast search: one chain of rows.
fn encode_fast(traj: &Trajectory, p: &EncoderParams) -> Result<Encoded, EncodeError> {
    // The fast chain of rows can run into a state from which no row
    // passes (seen on sample times jittered by 9 % of the interval);
    // the full search, with its four variants, then encodes it.
    let v = Variant {
        spans: p.spans,
        warps: false,
        moving: p.start_velocity,
        long: false,
    };
    match run_with(traj, p, v, true, &Bound::new()) {
        Ok(Searched::Stream(e)) => Ok(*e),
        _ => encode(
            traj,
            &EncoderParams {
                effort: Effort::Best,
                ..*p
            },
        ),
    }
}

#[cfg(test)]
mod test_util {
    //! Trajectories and checks shared by the encoder's unit tests.

    use super::session::{Samples, Session};
    use super::EncoderParams;
    use crate::stream::Row;
    use crate::trajectory::Trajectory;
    use alloc::vec::Vec;

    /// `n` samples 1 ms apart of the joints `f(t)`.
    pub fn sampled(n: usize, joints: usize, f: impl Fn(usize, f64) -> f64) -> Trajectory {
        let t: Vec<f64> = (0..n).map(|k| k as f64 * 1e-3).collect();
        let q = (0..joints)
            .map(|j| t.iter().map(|&x| f(j, x)).collect())
            .collect();
        Trajectory::new(t, q).expect("valid trajectory")
    }

    /// A rest-to-rest move over `dur` seconds with a smooth (cosine) speed
    /// profile, scaled by `amp`.
    pub fn move_(t: f64, dur: f64, amp: f64) -> f64 {
        let s = (t / dur).clamp(0.0, 1.0);
        amp * (s - crate::math::sin(2.0 * core::f64::consts::PI * s)
            / (2.0 * core::f64::consts::PI))
    }

    /// A session over `traj` with `p`, and its samples.
    pub(super) fn session<'a>(traj: &'a Trajectory, p: &EncoderParams) -> (Session, Samples<'a>) {
        let s = Session::new(traj, p).expect("valid parameters");
        let samples = Samples {
            t: traj.times(),
            q: traj.columns(),
        };
        (s, samples)
    }

    /// The largest error, over every sample the rows cover, between the
    /// samples and what a joint decodes from the session's start record
    /// and `rows` (not the encoder's own estimate).
    pub(super) fn decoded_error(traj: &Trajectory, s: &Session, rows: &[Row]) -> f64 {
        let segs = super::segments(&s.start, rows, None, s.t0);
        let mut worst = 0.0f64;
        for (j, js) in segs.iter().enumerate() {
            let Some(last) = js.last() else { continue };
            let end = last.t0 + last.dur;
            for (k, &t) in traj.times().iter().enumerate() {
                if t > end + 1e-9 {
                    break;
                }
                let seg = js
                    .iter()
                    .find(|sg| t <= sg.t0 + sg.dur + 1e-9)
                    .expect("a segment covers t");
                worst = worst.max(crate::math::abs(seg.eval(t).p - traj.joint(j)[k]));
            }
        }
        worst
    }
}
