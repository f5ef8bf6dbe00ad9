//! The full search's whole-trajectory searches ("variants": span search ×
//! time warps × start velocities, each with and without time laws), the
//! bound that stops a search which can no longer win, and the pick.
//!
//! **Bound.** Every finished stream (the jerk-profile stream's and each
//! variant's) lowers a shared [`Bound`], its bits. A search whose rows so
//! far, tidied as a finished stream would be ([`tidy`]), already cost more
//! than the bound stops: rows are only ever added, and tidying a longer
//! stream can only remove less (every reduction [`tidy`] makes applies to
//! a prefix wherever it applies to the whole), so its stream would have
//! come out longer than one already found, and the pick, which keeps the
//! shortest (the earlier on a tie; the profile stream only where strictly
//! shorter), is the same whichever searches stopped and when. On two
//! threads the bound's history depends on timing; the stream does not.
//! A search with laws that has taken no law row but may yet (shared rows)
//! runs to its end: whether its law-free twin runs depends on it.

use super::params::{validate, EncodeError, EncoderParams, Spans};
use super::session::{self, Session};
use super::{fit, Encoded};
use crate::stream::Predictors;
use crate::trajectory::Trajectory;
use alloc::vec::Vec;
use core::sync::atomic::{AtomicU32, Ordering};

/// The bits of the shortest stream finished so far, shared by the
/// searches (32-bit: the target's atomics; a stream of 2³² bits or more
/// sets no bound).
#[derive(Debug)]
pub(super) struct Bound(AtomicU32);

impl Bound {
    /// No stream yet.
    pub fn new() -> Self {
        Self(AtomicU32::new(u32::MAX))
    }

    /// A finished stream: the bound is at most its bits.
    pub fn offer(&self, e: &Encoded) {
        let bits = u32::try_from(e.bits()).unwrap_or(u32::MAX);
        self.0.fetch_min(bits, Ordering::Relaxed);
    }

    /// The bound, if any.
    fn get(&self) -> Option<u64> {
        match self.0.load(Ordering::Relaxed) {
            u32::MAX => None,
            b => Some(u64::from(b)),
        }
    }
}

/// How a search ended.
#[derive(Debug)]
pub(super) enum Searched {
    /// Its stream, tidied (boxed: the other kind is a flag).
    Stream(alloc::boxed::Box<Encoded>),
    /// Stopped: its stream would have been longer than the bound.
    Beaten {
        /// Its stream took a law row (a search stops only where this is
        /// known: a row took one, or none can).
        law: bool,
    },
}

/// One search's stream, and the same search without time laws where the
/// first took a law row.
pub(super) type VariantResult = (
    Result<Searched, EncodeError>,
    Option<Result<Searched, EncodeError>>,
);

/// One whole-trajectory search: its span search, with or without warps,
/// with or without start velocities, and (shared spans) with or without
/// the long-row bias ([`session::LONG_ROW_BIAS`]).
#[derive(Debug, Clone, Copy)]
pub(super) struct Variant {
    pub spans: Spans,
    pub warps: bool,
    pub moving: bool,
    pub long: bool,
}

/// The full search's variants, in the order their streams are compared:
/// span searches × with and without warps, each with start velocities
/// (where the first samples move) and from rest; with both span searches
/// (`Spans::Best`), then the shared one with the long-row bias the same
/// ways (last, so that a tie keeps the plain search's stream).
pub(super) fn variants(traj: &Trajectory, p: &EncoderParams) -> Result<Vec<Variant>, EncodeError> {
    let spans: &[Spans] = match p.spans {
        Spans::Best => &[Spans::Shared, Spans::PerJoint],
        Spans::Shared => &[Spans::Shared],
        Spans::PerJoint => &[Spans::PerJoint],
    };
    // Warped blocks are chosen greedily, by their own bits; their end
    // states can make later segments dearer (up to 5 % more bits on some
    // generated files), so a stream without warps is encoded too.
    let warps: &[bool] = if p.warps { &[true, false] } else { &[false] };
    // A moving start is chosen by bits too: a planner's move that begins
    // slowly can cost fewer bits from rest (the paper's PVT5, whose data
    // begin 28 ms into the motion).
    let cfg = validate(traj, p)?;
    let moving: &[bool] = if p.start_velocity
        && session::start_velocities(traj, &cfg, p.tol) != [0; crate::stream::MAX_JOINTS]
    {
        &[true, false]
    } else {
        &[false]
    };
    let v: Vec<_> = spans
        .iter()
        .flat_map(|&spans| warps.iter().map(move |&warps| (spans, warps)))
        .flat_map(|(spans, warps)| {
            moving.iter().map(move |&moving| Variant {
                spans,
                warps,
                moving,
                long: false,
            })
        })
        .collect();
    let mut v = v;
    if p.spans == Spans::Best {
        let long: Vec<_> = v
            .iter()
            .filter(|x| x.spans == Spans::Shared)
            .map(|&x| Variant { long: true, ..x })
            .collect();
        v.extend(long);
    }
    if v.is_empty() {
        return Err(EncodeError::BadParameter("spans"));
    }
    Ok(v)
}

/// One whole-trajectory search, stopped where its rows so far already
/// cost more than `bound`; a finished stream lowers the bound.
pub(super) fn run_with(
    traj: &Trajectory,
    p: &EncoderParams,
    v: Variant,
    laws: bool,
    bound: &Bound,
) -> Result<Searched, EncodeError> {
    let mut enc = Session::new(
        traj,
        &EncoderParams {
            spans: v.spans,
            warps: v.warps,
            laws: laws && p.laws,
            start_velocity: v.moving,
            ..*p
        },
    )?;
    if v.long {
        enc.row_bias = session::LONG_ROW_BIAS;
    }
    // Bits of the rows as they stand (tidying only removes bits): the
    // tidied prefix is formed only once they pass the bound, and then
    // again after every eighth more rows (at least 8), so that the checks
    // cost O(rows) in all.
    let mut raw = u64::from(enc.start.bit_len());
    let mut counted = 0;
    let mut next_check = 0;
    let mut law = false;
    while enc.step(traj.times(), traj.columns())? {
        let cfg = enc.start.config;
        for r in &enc.rows[counted..] {
            raw += u64::from(r.bit_len(&cfg));
            law |= r.law.is_some();
        }
        counted = enc.rows.len();
        // Where a later row may yet take a law and none has, whether the
        // law-free search belongs to the pick ([`run_variant`]) is known
        // only at the end: such a search runs to its end.
        let Some(b) = bound.get() else { continue };
        if (law || !enc.may_take_laws()) && raw > b && counted >= next_check {
            let prefix = Encoded {
                start: enc.start,
                rows: enc.rows.clone(),
                t0: enc.t0,
                atoms: enc.p.atoms,
            };
            if tidy(prefix).bits() > b {
                return Ok(Searched::Beaten { law });
            }
            next_check = counted + (counted / 8).max(8);
        }
    }
    let e = tidy(enc.finish());
    bound.offer(&e);
    Ok(Searched::Stream(alloc::boxed::Box::new(e)))
}

/// A finished search's stream with what no row uses taken out of its
/// configuration: the per-row law flag, wide orders, the predictors.
/// Applied to a prefix of a stream it removes at least as much from each
/// row (a reduction that applies to the whole applies to every prefix),
/// so the tidied prefix's bits bound the tidied stream's from below.
fn tidy(mut e: Encoded) -> Encoded {
    // No row took a law: drop the per-row law flag (the rows are the
    // same; each is a bit shorter).
    if !e.rows.iter().any(|r| r.law.is_some()) {
        e.start.config.laws = false;
    }
    // No block has more bubbles than a narrow stream allows: narrow (a
    // block with the most is one bit shorter, and a block with bubbles
    // three shorter for its orders) where no row grows with narrow orders
    // (one 3-bit order for the bubbles).
    let narrow = crate::stream::NARROW_BUBBLES + e.start.config.cont.order() + 1;
    if e.start.config.wide
        && !e
            .rows
            .iter()
            .any(|r| r.blocks.iter().any(|b| usize::from(b.n) > narrow))
    {
        let wide = e.start.config;
        let cfg = crate::stream::StreamConfig {
            wide: false,
            ..wide
        };
        let mut rows = e.rows.clone();
        for row in &mut rows {
            for b in row.blocks.iter_mut().filter(|b| b.n > 0) {
                fit::set_orders(b, &cfg);
            }
        }
        if rows
            .iter()
            .zip(&e.rows)
            .all(|(n, w)| n.bit_len(&cfg) <= w.bit_len(&wide))
        {
            e.rows = rows;
            e.start.config.wide = false;
        }
    }
    // No block was predicted: no predictors (and no prediction bits).
    if !e.rows.iter().any(|r| r.blocks.iter().any(|b| b.pred)) {
        e.start.config.pred = Predictors::default();
    }
    e
}

/// One variant of the full search: its stream, and, where it took a law
/// row, the same search without laws (law rows are chosen greedily too, by
/// bits per tick: `mdlg gen ptp --seed 1` at 1e-4 took 15 907 wire bits
/// with the laws it took, 15 814 without). Both stop where `bound` says
/// they cannot win.
pub(super) fn run_variant(
    traj: &Trajectory,
    p: &EncoderParams,
    v: Variant,
    bound: &Bound,
) -> VariantResult {
    let first = run_with(traj, p, v, true, bound);
    let law = match &first {
        Ok(Searched::Stream(e)) => e.rows.iter().any(|r| r.law.is_some()),
        Ok(Searched::Beaten { law }) => *law,
        Err(_) => false,
    };
    let again = law.then(|| run_with(traj, p, v, false, bound));
    (first, again)
}

/// The shortest stream that passes, in variant order (a tie keeps the
/// earlier); any search can fail where another passes (a chain of segments
/// that runs into a state no segment recovers from). A beaten search is
/// passed over: some finished stream is shorter than it.
pub(super) fn pick(results: Vec<VariantResult>) -> Result<Encoded, EncodeError> {
    let mut best: Option<Encoded> = None;
    let mut err = None;
    for (first, again) in results {
        for res in core::iter::once(first).chain(again) {
            match res {
                Ok(Searched::Stream(e)) => {
                    if best.as_ref().is_none_or(|b| e.bits() < b.bits()) {
                        best = Some(*e);
                    }
                }
                Ok(Searched::Beaten { .. }) => {}
                Err(e) => err = err.or(Some(e)),
            }
        }
    }
    match (best, err) {
        (Some(b), _) => Ok(b),
        (None, Some(e)) => Err(e),
        (None, None) => Err(EncodeError::BadParameter("spans")),
    }
}

#[cfg(all(test, feature = "std"))]
mod tests {
    use super::super::test_util::{move_, sampled};
    use super::super::{encode, profile, shorter, smooth_params};
    use super::*;

    /// The paper's PVT5: a lap under one time law, sampled every 25 ms,
    /// beginning in motion (law rows and lead-ins, start velocities).
    fn pvt5() -> Trajectory {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/paper/PVT5.csv");
        crate::csv_io::read_csv_file(path).unwrap()
    }

    /// Moves of different lengths per joint, with rests (the per-joint
    /// search's kind of data).
    fn moves() -> Trajectory {
        sampled(2500, 4, |j, t| {
            let d = 0.4 + 0.3 * j as f64;
            move_(t, d, 0.6 - 0.2 * j as f64) + move_((t - 1.2).max(0.0), d, 0.4)
        })
    }

    fn cases() -> Vec<(Trajectory, EncoderParams)> {
        let mut v = Vec::new();
        for tol in [1e-4, 1e-5] {
            let p = EncoderParams {
                tol,
                ..EncoderParams::DEFAULT
            };
            v.push((pvt5(), p));
            v.push((moves(), p));
        }
        v
    }

    /// The raw rows of one search, step by step, without a bound.
    fn raw(traj: &Trajectory, p: &EncoderParams, v: Variant) -> Encoded {
        let mut enc = Session::new(
            traj,
            &EncoderParams {
                spans: v.spans,
                warps: v.warps,
                start_velocity: v.moving,
                ..*p
            },
        )
        .unwrap();
        while enc.step(traj.times(), traj.columns()).unwrap() {}
        enc.finish()
    }

    #[test]
    fn a_tidied_prefix_never_costs_more_than_the_tidied_stream() {
        let mut laws = 0;
        for (traj, p) in cases() {
            let p = smooth_params(&traj, &p);
            for v in variants(&traj, &p).unwrap() {
                let e = raw(&traj, &p, v);
                laws += e.rows.iter().filter(|r| r.law.is_some()).count();
                let whole = tidy(e.clone()).bits();
                assert!(whole <= e.bits());
                for k in 0..=e.rows.len() {
                    let prefix = Encoded {
                        rows: e.rows[..k].to_vec(),
                        ..e.clone()
                    };
                    assert!(tidy(prefix).bits() <= whole, "{v:?}: prefix of {k} rows");
                }
            }
        }
        assert!(laws > 0, "no case took a law row");
    }

    #[test]
    fn the_bound_stops_searches_and_changes_no_stream() {
        let mut beaten = 0;
        for (traj, p) in cases() {
            let p = smooth_params(&traj, &p);
            let vs = variants(&traj, &p).unwrap();
            // Every search to its end, each with a bound of its own.
            let free: Vec<_> = vs
                .iter()
                .map(|&v| run_variant(&traj, &p, v, &Bound::new()))
                .collect();
            let want = shorter(profile::encode(&traj, &p).map(|pr| pr.enc), pick(free)).unwrap();
            // Shared: what `encode` does.
            let bound = Bound::new();
            for &v in &vs {
                let (a, b) = run_variant(&traj, &p, v, &bound);
                beaten += core::iter::once(a)
                    .chain(b)
                    .filter(|r| matches!(r, Ok(Searched::Beaten { .. })))
                    .count();
            }
            let got = encode(&traj, &p).unwrap();
            assert_eq!(got.start, want.start);
            assert_eq!(got.rows, want.rows);
        }
        assert!(beaten > 0, "no search was stopped");
    }
}
