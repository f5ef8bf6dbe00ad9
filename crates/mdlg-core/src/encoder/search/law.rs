//! Rows on a shared time law ([`Law`]): one planned move (every joint a
//! function of one path parameter) coded as one row whose blocks all run
//! on the law, found by [`crate::encoder::lawfit`]. Where the data begin
//! in motion, a short plain lead-in row first takes the joints into the
//! start state the law's fit asks for, and the law row is planned to
//! follow it ([`LawPlan`]).

use super::super::fit::{add_prediction, set_orders, Choice, Fitter, Shape};
use super::super::lawfit::LawProblem;
use super::super::session::{LawPlan, RowChoice, RowSpan, Samples, Session, KNOT_EPS};
use crate::linalg::cholesky_solve;
use crate::poly::{Law, Segment, State, MAX_COEFS};
use crate::stream::{block_segment, member_iter, predict, Block, Row, MAX_JOINTS, MAX_STEP_EXP};
use alloc::vec::Vec;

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

/// A joint counts as at rest at a move's end when its samples stay within
/// this fraction of tol for [`REST_SAMPLES`] samples.
const REST_BAND: f64 = 0.5;
const REST_SAMPLES: usize = 4;

/// A lead-in row's end position must lie this close to the law row's start
/// \[tol\].
const LEAD_IN_POS_TOL: f64 = 0.25;

/// A joint starts a law row from rest below this speed \[rad/s\].
const REST_V: f64 = 1e-9;

/// End value of the C1 end-slope term: `H₁'(1) = 27/4` (and `H₀(1) = 1`,
/// every other end value 0).
const H1_END_SLOPE: f64 = 6.75;

/// A law row (or a lead-in and the law row planned after it) and its rate
/// over both.
pub(in crate::encoder) struct LawCandidate {
    /// Bits per tick over the lead-in and the law row.
    pub rate: f64,
    /// The row to emit now and the joints' states after it.
    pub row: Row,
    pub ends: [State; MAX_JOINTS],
    /// The law row to emit next, after a lead-in.
    pub plan: Option<LawPlan>,
}

impl Session {
    /// The row from `tick` (joint states `states`) of span `len` \[ticks\]
    /// in which every member's block runs on `law` (or holds), with its
    /// bits and end states; `None` if a joint has no passing block, no
    /// joint moves, or the row is too long.
    pub(in crate::encoder) fn try_law_row(
        &self,
        fitter: &mut Fitter<'_>,
        s: Samples<'_>,
        (tick, states): (u64, &[State; MAX_JOINTS]),
        len: u64,
        law: Law,
    ) -> Option<RowChoice> {
        let (t, q) = (s.t, s.q);
        let span = self.row_samples(t, tick, len);
        let (lo, hi, ka) = (span.lo, span.hi, span.ka);
        let dur = span.kb - span.ka;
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
            let holds =
                (lo..hi).all(|i| crate::math::abs(hold.pos_at(t[i]) - q[j][i]) <= self.p.tol);
            let iv = span.from(states[j]);
            let plain = if holds {
                Some(Choice {
                    block: Block::default(),
                    bits: 1,
                    end: hold.end_state(),
                    seg: hold,
                })
            } else {
                fitter.best_block_in(&q[j], iv, Shape::law(law))
            };
            let c = self.with_prediction(fitter, (&row, &segs, j), plain, &q[j], iv)?;
            row.blocks[j] = c.block;
            ends[j] = c.end;
            segs[j] = c.seg;
            moving |= c.block.n > 0 || c.block.pred;
        }
        let bits = row.bit_len(&self.cfg);
        (moving && bits <= crate::stream::MAX_ROW_BITS).then_some(RowChoice { bits, row, ends })
    }

    /// A plain row of span `len` from the current tick whose members end
    /// in the states `target` (as nearly as quantisation allows: end-point
    /// terms only), if every sample stays within tol.
    fn lead_in_row(
        &self,
        s: Samples<'_>,
        len: u64,
        target: &[State; MAX_JOINTS],
        vtol: f64,
    ) -> Option<RowChoice> {
        let span = self.row_samples(s.t, self.tick(), len);
        let (ka, dur) = (span.ka, span.kb - span.ka);
        let mut row = Row {
            members: self.sched.members(),
            ..Row::default()
        };
        let mut ends = self.state;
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
            let mut found: Option<LeadInBlock> = None;
            for p in core::iter::once(None).chain(pred.map(Some)) {
                let goal = (target[j], vtol);
                if let Some(b) = self.lead_in_block(s, &span, j, p, goal)? {
                    if found.as_ref().is_none_or(|f| b.bits < f.bits) {
                        found = Some(b);
                    }
                }
            }
            let b = found?;
            row.blocks[j] = b.block;
            ends[j] = b.seg.end_state();
            segs[j] = b.seg;
        }
        let bits = row.bit_len(&self.cfg);
        (bits <= self.row_budget()).then_some(RowChoice { bits, row, ends })
    }

    /// Joint `j`'s shortest lead-in block over `span` (a residual on `p`
    /// if given) that ends near `target` (velocity within `vtol`) and
    /// meets tol at every sample: the end-point terms set to the target,
    /// bubbles (which leave the end state alone) for the samples in
    /// between, fewest first; the shortest over the steps that end near
    /// enough.
    /// `Some(None)`: no such block; `None`: a coefficient beyond the coded
    /// range (no lead-in row of this span exists).
    fn lead_in_block(
        &self,
        s: Samples<'_>,
        span: &RowSpan,
        j: usize,
        p: Option<Segment>,
        (target, vtol): (State, f64),
    ) -> Option<Option<LeadInBlock>> {
        let (t, q) = (s.t, s.q);
        let (lo, hi, ka) = (span.lo, span.hi, span.ka);
        let dur = span.kb - span.ka;
        let r = self.cfg.cont.order();
        let within = |seg: &Segment| {
            (lo..hi).all(|i| crate::math::abs(seg.pos_at(t[i]) - q[j][i]) <= self.p.tol)
        };
        let seg_of = |b: &Block| {
            let mut seg = block_segment(&self.cfg, b, None, None, (ka, dur), self.state[j]);
            if let Some(ps) = &p {
                add_prediction(&mut seg, ps);
            }
            seg
        };
        let hold = seg_of(&Block::default());
        let (hp, hdq, _) = hold.eval_tau(1.0);
        let c = [target.p - hp, (target.v * dur - hdq) / H1_END_SLOPE];
        let ne = (r + 1).min(2);
        let taus: Vec<f64> = (lo..hi).map(|i| (t[i] - ka) / dur).collect();
        let mut found: Option<LeadInBlock> = None;
        for st in 0..=MAX_STEP_EXP {
            let step = self.cfg.step(st);
            let mut blk = Block {
                n: ne as u8,
                s: st,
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
            // A predicted joint's state follows its predictors' (and so
            // does its prediction in the law row): no target.
            let ends_near = p.is_some()
                || crate::math::abs(e.p - target.p) <= LEAD_IN_POS_TOL * self.p.tol
                    && (r == 0 || crate::math::abs(e.v - target.v) <= vtol);
            if !ends_near {
                continue;
            }
            let y: Vec<f64> = (lo..hi)
                .zip(&taus)
                .map(|(i, &tk)| q[j][i] - base.pos_tau(tk))
                .collect();
            for nb in 0..=LEAD_IN_BUBBLES.min(self.p.max_bubbles) {
                let mut b = blk;
                if nb > 0 {
                    let Some(h) = bubble_fit(r, ne, nb, &taus, &y) else {
                        break;
                    };
                    b.n = (ne + nb) as u8;
                    for (z, &v) in b.z[ne..ne + nb].iter_mut().zip(&h[..nb]) {
                        *z = crate::math::round(v / step) as i64;
                    }
                }
                if b.z[..usize::from(b.n)].iter().all(|&z| z == 0) {
                    b = Block {
                        pred: p.is_some(),
                        ..Block::default()
                    };
                }
                set_orders(&mut b, &self.cfg);
                let seg = seg_of(&b);
                if within(&seg) {
                    let bits = b.bit_len_in(&self.cfg, p.is_some());
                    if found.as_ref().is_none_or(|f| bits < f.bits) {
                        found = Some(LeadInBlock {
                            block: b,
                            seg,
                            bits,
                        });
                    }
                    break;
                }
            }
        }
        Some(found)
    }

    /// Whether a row of this session may yet carry a time law: laws are
    /// on and its rows are shared (only the shared row search asks
    /// [`Self::law_candidate`], and a law row carries every joint).
    pub(in crate::encoder) fn may_take_laws(&self) -> bool {
        self.cfg.laws && self.p.spans != crate::encoder::Spans::PerJoint
    }

    /// The law row, or a short plain row and the law row after it (found
    /// by [`crate::encoder::lawfit`]), that covers the most ticks at the
    /// fewest bits per tick from the current tick to the end of the
    /// trajectory or of a move (where every joint comes to rest), if any
    /// passes. `kinks`: the row window's switch points (relative ticks);
    /// `best_len`: the plain search's best span.
    pub(in crate::encoder) fn law_candidate(
        &mut self,
        fitter: &mut Fitter<'_>,
        s: Samples<'_>,
        (max_len, win_hi): (u64, usize),
        kinks: &[u64],
        best_len: u64,
    ) -> Option<LawCandidate> {
        let all = (1u16 << self.cfg.joints) - 1;
        if !self.cfg.laws || u16::from(self.sched.members()) != all {
            return None;
        }
        let mut best: Option<LawCandidate> = None;
        for e in self.law_ends(s, (max_len, win_hi), kinks, best_len) {
            self.law_tried.push(e);
            if let Some(c) = self.law_to(fitter, s, e, kinks) {
                if best.as_ref().is_none_or(|b| c.rate < b.rate) {
                    best = Some(c);
                }
            }
        }
        best
    }

    /// The ends a law row from the current tick may have: the trajectory's
    /// (if in reach) and every switch after which all joints rest for a few
    /// samples, long enough to pay for a law, not tried before, one per
    /// cluster of neighbouring ends.
    fn law_ends(
        &self,
        s: Samples<'_>,
        (max_len, win_hi): (u64, usize),
        kinks: &[u64],
        best_len: u64,
    ) -> Vec<u64> {
        let tick = self.tick();
        let mut ends: Vec<u64> = Vec::new();
        if self.end_tick - tick <= max_len {
            ends.push(self.end_tick);
        }
        for &k in kinks {
            let i = s.t.partition_point(|&x| x < self.knot(tick + k) - KNOT_EPS);
            let rest = i + REST_SAMPLES <= win_hi
                && s.q.iter().all(|c| {
                    c[i..i + REST_SAMPLES]
                        .iter()
                        .all(|&v| crate::math::abs(v - c[i]) <= REST_BAND * self.p.tol)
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
        ends
    }

    /// The best law row ending at tick `e`, over the lead-ins of
    /// [`LAW_LEAD_INS`].
    fn law_to(
        &self,
        fitter: &mut Fitter<'_>,
        s: Samples<'_>,
        e: u64,
        kinks: &[u64],
    ) -> Option<LawCandidate> {
        let (t, q) = (s.t, s.q);
        let tick = self.tick();
        let r = self.cfg.cont.order();
        let mut best: Option<LawCandidate> = None;
        // The free-start laws of neighbouring lead-ins are alike: each
        // starts from the last.
        let mut prev_law = None;
        for k in LAW_LEAD_INS {
            if tick + k + MIN_LAW_TICKS > e {
                break;
            }
            let at = tick + k;
            let span = self.row_samples(t, at, e - at);
            let (lo, hi) = (span.lo, span.hi);
            let from_rest = k == 0
                && member_iter(self.sched.members(), self.cfg.joints)
                    .all(|j| crate::math::abs(self.state[j].v) <= REST_V);
            let problem = LawProblem {
                r,
                t: &t[lo..hi],
                joints: member_iter(self.sched.members(), self.cfg.joints)
                    .map(|j| (&q[j][lo..hi], self.state[j]))
                    .collect(),
                t0: span.ka,
                dur: span.kb - span.ka,
                free_start: k > 0,
            };
            // More switches than a trapezoidal move has: not one move.
            let Some(hints) = switch_hints(kinks, tick, (at, e)) else {
                break;
            };
            let Some((law, rms)) = problem.solve(from_rest, prev_law, &hints) else {
                continue;
            };
            if k > 0 {
                prev_law = Some(law);
            }
            // The trial fits already miss: no block of this law passes; far
            // off, no other lead-in will either (a move that is not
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
                let Some(c) = self.lead_in_for(s, (&problem, &law), k, &span) else {
                    continue;
                };
                (c.bits, Some(c.row), c.ends)
            };
            let Some(c) = self.try_law_row(fitter, s, (at, &start), e - at, law) else {
                continue;
            };
            let rate = f64::from(pre_bits + c.bits) / (e - tick) as f64;
            if best.as_ref().is_none_or(|b| rate < b.rate) {
                best = Some(match pre {
                    None => LawCandidate {
                        rate,
                        row: c.row,
                        ends: c.ends,
                        plan: None,
                    },
                    Some(p) => LawCandidate {
                        rate,
                        row: p,
                        ends: start,
                        plan: Some(LawPlan { at, end: e, law }),
                    },
                });
            }
        }
        best
    }
}

impl Session {
    /// The lead-in row of span `k` that takes the members into the start
    /// states the law's fit over `span` asks for, if one passes.
    fn lead_in_for(
        &self,
        s: Samples<'_>,
        (problem, law): (&LawProblem<'_>, &Law),
        k: u64,
        span: &RowSpan,
    ) -> Option<RowChoice> {
        let st = problem.start_states(law)?;
        let mut target = self.state;
        for (j, s) in member_iter(self.sched.members(), self.cfg.joints).zip(st) {
            target[j] = s;
        }
        // The law row's start slope in u is v·T/u'(0): a velocity error
        // that its bubbles can absorb.
        let vtol = LEAD_IN_SLOPE_TOL * self.p.tol * law.at(0.0).1 / (span.kb - span.ka);
        self.lead_in_row(s, k, &target, vtol)
    }
}

/// The switch points inside a law row from tick `at` to `e` (the row
/// window's `kinks`, relative to `tick`), one per cluster, as fractions of
/// the row; `None` if there are more than a trapezoidal move has
/// ([`LAW_MAX_SWITCHES`]).
fn switch_hints(kinks: &[u64], tick: u64, (at, e): (u64, u64)) -> Option<Vec<f64>> {
    let mut hints: Vec<f64> = Vec::new();
    let mut last = None;
    for &kk in kinks.iter().filter(|&&kk| tick + kk > at && tick + kk < e) {
        if last.is_none_or(|l| kk > l + LAW_END_GAP) {
            hints.push((tick + kk - at) as f64 / (e - at) as f64);
        }
        last = Some(kk);
    }
    (hints.len() <= LAW_MAX_SWITCHES).then_some(hints)
}

/// A lead-in block, its segment and bits.
struct LeadInBlock {
    block: Block,
    seg: Segment,
    bits: u32,
}

/// Least-squares coefficients of the bubbles `ne .. ne + nb` for the
/// residuals `y` at `taus` (the end-point terms fixed); `None` if fewer
/// samples than bubbles or singular.
fn bubble_fit(r: usize, ne: usize, nb: usize, taus: &[f64], y: &[f64]) -> Option<[f64; MAX_COEFS]> {
    let n = ne + nb;
    let mut g = [[0.0; MAX_COEFS]; MAX_COEFS];
    let mut h = [0.0; MAX_COEFS];
    for (&tk, &yk) in taus.iter().zip(y) {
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
        return None;
    }
    Some(h)
}

#[cfg(test)]
mod tests {
    use super::super::super::test_util::{decoded_error, sampled, session};
    use super::super::super::{EncoderParams, Spans};
    use super::*;

    /// A trapezoidal velocity profile from rest to rest over `dur`:
    /// accelerate for `acc`, cruise, brake for `acc`; position in 0 ..= 1.
    fn trapezoid(t: f64, dur: f64, acc: f64) -> f64 {
        let t = t.clamp(0.0, dur);
        let v = 1.0 / (dur - acc);
        let a = v / acc;
        if t < acc {
            0.5 * a * t * t
        } else if t < dur - acc {
            0.5 * a * acc * acc + v * (t - acc)
        } else {
            let r = dur - t;
            1.0 - 0.5 * a * r * r
        }
    }

    #[test]
    fn a_planned_move_is_one_law_row_within_tol() {
        // Every joint a multiple of one trapezoidal path parameter.
        let amp = [0.8, -0.5, 0.3];
        let traj = sampled(1001, 3, |j, t| amp[j] * trapezoid(t, 1.0, 0.25));
        let p = EncoderParams {
            tol: 1e-5,
            spans: Spans::Shared,
            ..EncoderParams::DEFAULT
        };
        let (mut sess, s) = session(&traj, &p);
        while sess.step(s.t, s.q).unwrap() {}
        let law_rows: Vec<&Row> = sess.rows.iter().filter(|r| r.law.is_some()).collect();
        assert!(!law_rows.is_empty(), "a law row is taken");
        // The law row covers most of the move.
        let longest = law_rows.iter().map(|r| r.ticks[0]).max().unwrap();
        assert!(longest >= 800, "law row of {longest} ticks");
        let e = decoded_error(&traj, &sess, &sess.rows);
        assert!(e <= p.tol, "decoded error {e}");
    }
}
