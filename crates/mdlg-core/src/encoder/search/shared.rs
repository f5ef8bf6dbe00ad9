//! Shared knots ([`Spans::Shared`](crate::encoder::Spans::Shared)): every
//! member joint's segment gets the same span. Rows of growing length are
//! tried (geometric steps and lengths ending on likely switch points); in
//! each, every member takes its cheapest passing block ([`Fitter`]). The
//! few rows with the fewest bits per tick
//! ([`EncoderParams::lookahead`](crate::encoder::EncoderParams::lookahead))
//! are judged together with the cheapest row that would follow each: the
//! cheapest by its own rate wins unless another's rate over the two rows
//! is lower by more than [`FOLLOW_MARGIN`] (with a row bias, the longest
//! row within that fraction of the fewest bits per tick wins instead:
//! [`Session::row_bias`]), and a row on a time law ([`super::law`]) that
//! covers the move for fewer beats either.

use super::super::fit::{Choice, Fitter, Shape};
use super::super::params::EncodeError;
use super::super::session::{cheapest_rate, Lengths, RowChoice, Samples, Session, MAX_FAILS};
use crate::poly::{Segment, State};
use crate::stream::{member_iter, predict, Row, MAX_JOINTS};
use alloc::vec::Vec;

/// A candidate row other than the cheapest by its own bits per tick is
/// taken only where, with the row estimated to follow it, it costs this
/// fraction less than the cheapest with its follower: the follower is an
/// estimate (unwarped blocks, its own successor unseen), and a smaller
/// difference moves knots for nothing (the paper's circle at 1e-6 rad:
/// 7,526 wire bits without the margin against 7,527 with it, the tool
/// error 6.18 µm against 5.82 µm). Over the suite's 56 runs (`mdlg encode
/// --json`): 253,342 wire bits without it, 252,665 with it.
const FOLLOW_MARGIN: f64 = 0.01;

impl Session {
    /// The shared-knot row at the current tick and the joints' end states.
    pub(in crate::encoder) fn shared_row(
        &mut self,
        fitter: &mut Fitter<'_>,
        s: Samples<'_>,
        lens: &Lengths,
        max_len: u64,
        win_hi: usize,
    ) -> Result<(Row, [State; MAX_JOINTS]), EncodeError> {
        let mut cands: Vec<u64> = Vec::new();
        cands.extend_from_slice(&lens.geo);
        cands.extend_from_slice(&lens.kinks);
        cands.sort_unstable();
        cands.dedup();
        let mut best: Option<(f64, RowChoice)> = None;
        // The lowest rate seen (the bias is a fraction of it).
        let mut lowest = f64::INFINITY;
        let mut fails = 0;
        // The look-ahead's candidates: the `la` cheapest rows by rate (the
        // longest first among equal rates), in that order. The long-row
        // variants keep their own rule.
        let la = if self.row_bias == 0.0 {
            self.p.lookahead
        } else {
            1
        };
        let mut cheapest: Vec<(f64, u64, RowChoice)> = Vec::new();
        for &len in &cands {
            if let Some(c) = self.try_row(fitter, s, len) {
                fails = 0;
                let rate = f64::from(c.bits) / len as f64;
                if la > 1 {
                    let at = cheapest
                        .partition_point(|x| x.0.total_cmp(&rate).then(len.cmp(&x.1)).is_lt());
                    if at < la {
                        cheapest.insert(at, (rate, len, c));
                        cheapest.truncate(la);
                    }
                }
                lowest = lowest.min(rate);
                if rate <= lowest * (1.0 + self.row_bias) {
                    best = Some((rate, c));
                }
            } else {
                fails += 1;
                if fails >= MAX_FAILS {
                    break;
                }
            }
        }
        // The cheapest rows judged with the best row that would follow
        // each: a row's end states decide what the next row costs, which
        // its own rate does not see.
        if cheapest.len() > 1 {
            let tick = self.tick();
            let mut best_rate = f64::INFINITY;
            for &(rate, len, c) in &cheapest {
                let next = self.follower_rate(fitter, s, (tick + len, tick + max_len), &c.ends);
                let r = match next {
                    Some((b2, l2)) => f64::from(c.bits + b2) / (len + l2) as f64,
                    None => rate,
                };
                // The cheapest by its own rate first; another only where
                // the estimate says it saves more than FOLLOW_MARGIN.
                if best_rate == f64::INFINITY || r < best_rate * (1.0 - FOLLOW_MARGIN) {
                    best_rate = r;
                    best = Some((rate, c));
                }
            }
        }
        let Some((rate, plain)) = best else {
            return Err(self.unencodable(fitter, s));
        };
        let best_len = u64::from(plain.row.ticks[self.first_member(&plain.row)]);
        let law = self.law_candidate(fitter, s, (max_len, win_hi), &lens.kinks, best_len);
        match law {
            Some(l) if l.rate < rate => {
                self.law_plan = l.plan;
                Ok((l.row, l.ends))
            }
            _ => Ok((plain.row, plain.ends)),
        }
    }

    /// The cheapest-rate shared row (bits, ticks) from tick `from` with the
    /// joints in `states`, ending no later than `limit`; unwarped blocks
    /// (an estimate of what would follow a candidate row).
    fn follower_rate(
        &self,
        fitter: &mut Fitter<'_>,
        s: Samples<'_>,
        (from, limit): (u64, u64),
        states: &[State; MAX_JOINTS],
    ) -> Option<(u32, u64)> {
        if from >= limit {
            return None;
        }
        fitter.try_warps = false;
        let best = cheapest_rate(limit - from, |len| {
            self.try_row_at(fitter, s, (from, states), len)
                .map(|c| c.bits)
        });
        fitter.try_warps = true;
        best
    }

    /// The row of span `len` \[ticks\] in which every member joint takes its
    /// cheapest passing block, with its bits and the joints' end states;
    /// `None` if a joint has no passing block or the row exceeds
    /// [`PLAIN_ROW_BITS`](super::PLAIN_ROW_BITS).
    pub(in crate::encoder) fn try_row(
        &self,
        fitter: &mut Fitter<'_>,
        s: Samples<'_>,
        len: u64,
    ) -> Option<RowChoice> {
        self.try_row_at(fitter, s, (self.tick(), &self.state), len)
    }

    /// [`Self::try_row`] from tick `at` with the joints in `states`.
    fn try_row_at(
        &self,
        fitter: &mut Fitter<'_>,
        s: Samples<'_>,
        (at, states): (u64, &[State; MAX_JOINTS]),
        len: u64,
    ) -> Option<RowChoice> {
        let span = self.row_samples(s.t, at, len);
        let mut row = Row {
            members: self.sched.members(),
            ..Row::default()
        };
        let mut ends = *states;
        let hold = Segment::hold(span.ka, span.kb - span.ka, State::default(), self.cfg.cont);
        let mut segs = [hold; MAX_JOINTS];
        for j in member_iter(row.members, self.cfg.joints) {
            row.ticks[j] = len as u32;
            let iv = span.from(states[j]);
            let plain = fitter.best_block(&s.q[j], iv);
            let c = self.with_prediction(fitter, (&row, &segs, j), plain, &s.q[j], iv)?;
            row.blocks[j] = c.block;
            ends[j] = c.end;
            segs[j] = c.seg;
        }
        // A row must fit one frame.
        let bits = row.bit_len(&self.cfg);
        (bits <= self.row_budget()).then_some(RowChoice { bits, row, ends })
    }

    /// Member `j`'s block in `row` (the members before `j` chosen, their
    /// segments in `segs`): `plain`, or where `j` is predictable
    /// ([`Row::predictable`]) the cheaper of `plain` plus its prediction
    /// bit and a residual on the prediction.
    pub(in crate::encoder) fn with_prediction(
        &self,
        fitter: &mut Fitter<'_>,
        (row, segs, j): (&Row, &[Segment; MAX_JOINTS], usize),
        plain: Option<Choice>,
        qj: &[f64],
        iv: super::super::fit::Interval,
    ) -> Option<Choice> {
        if !row.predictable(&self.cfg, j) {
            return plain;
        }
        let mut base = Segment::hold(iv.t0, iv.dur, iv.start, self.cfg.cont);
        predict(&mut base, &self.cfg.pred, j, segs);
        let first = member_iter(self.cfg.pred.of(j), self.cfg.joints).next()?;
        let shape = match row.law {
            Some(law) => Shape::law(law),
            None => Shape {
                warp: row.blocks[first].warp,
                law: None,
            },
        };
        fitter.pred = Some(base);
        let residual = fitter.best_block_in(qj, iv, shape);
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
}

#[cfg(test)]
mod tests {
    use super::super::super::test_util::{decoded_error, move_, sampled, session};
    use super::super::super::{EncoderParams, Spans};
    use super::*;

    #[test]
    fn every_candidate_row_meets_tol_where_a_joint_decodes_it() {
        let traj = sampled(800, 3, |j, t| {
            move_(t - 0.05 * j as f64, 0.6, 0.4 + 0.2 * j as f64)
        });
        let p = EncoderParams {
            tol: 1e-5,
            spans: Spans::Shared,
            ..EncoderParams::DEFAULT
        };
        let (sess, s) = session(&traj, &p);
        let mut f = Fitter::new(sess.cfg, &p, s.t, Default::default());
        f.window_hi = s.t.len();
        let mut passed = 0;
        for len in [1, 10, 50, 200, 400] {
            let Some(c) = sess.try_row(&mut f, s, len) else {
                continue;
            };
            passed += 1;
            assert_eq!(c.bits, c.row.bit_len(&sess.cfg));
            assert!(c.bits <= sess.row_budget());
            assert!(member_iter(c.row.members, 3).all(|j| c.row.ticks[j] == len as u32));
            let e = decoded_error(&traj, &sess, &[c.row]);
            assert!(e <= p.tol, "len {len}: decoded error {e}");
        }
        assert!(passed >= 3, "short rows of a smooth move pass");
    }

    #[test]
    fn the_shared_search_picks_the_lowest_rate_it_tried() {
        let traj = sampled(500, 2, |j, t| move_(t, 0.45, 0.3 * (1 + j) as f64));
        // Greedy: no row judged with the one after it.
        let p = EncoderParams {
            tol: 1e-4,
            spans: Spans::Shared,
            laws: false,
            lookahead: 1,
            ..EncoderParams::DEFAULT
        };
        let (mut sess, s) = session(&traj, &p);
        let mut f = Fitter::new(sess.cfg, &p, s.t, Default::default());
        let (max_len, win_hi, lens) = row_window(&sess, &mut f, s);
        let (row, _) = sess.shared_row(&mut f, s, &lens, max_len, win_hi).unwrap();
        let len = row.ticks[0];
        let rate = f64::from(row.bit_len(&sess.cfg)) / f64::from(len);
        // Every length the scan tries (up to three failures in a row).
        let tried = tried_rates(&sess, &mut f, s, &lens);
        for &(other, r) in &tried {
            assert!(rate <= r, "{other}");
        }
        // With a row bias: the longest row within that fraction of the
        // lowest rate (here the bias moves the choice).
        let lowest = tried.iter().map(|x| x.1).fold(f64::INFINITY, f64::min);
        sess.row_bias = 0.2;
        let (biased, _) = sess.shared_row(&mut f, s, &lens, max_len, win_hi).unwrap();
        let blen = u64::from(biased.ticks[0]);
        let brate = f64::from(biased.bit_len(&sess.cfg)) / blen as f64;
        assert!(brate <= lowest * 1.2, "{brate} against {lowest}");
        assert!(blen > u64::from(len), "{blen} ticks, the plain {len}");
    }

    #[test]
    fn the_cheapest_rows_are_judged_with_the_row_that_would_follow() {
        let traj = sampled(900, 3, |j, t| {
            move_(t - 0.04 * j as f64, 0.8, 0.4 + 0.25 * j as f64)
        });
        let p = EncoderParams {
            tol: 1e-5,
            spans: Spans::Shared,
            laws: false,
            lookahead: 6,
            ..EncoderParams::DEFAULT
        };
        let (mut sess, s) = session(&traj, &p);
        let mut f = Fitter::new(sess.cfg, &p, s.t, Default::default());
        let (max_len, win_hi, lens) = row_window(&sess, &mut f, s);
        let (row, ends) = sess.shared_row(&mut f, s, &lens, max_len, win_hi).unwrap();
        let tick = sess.tick();
        let two_rows =
            |f: &mut Fitter<'_>, bits: u32, len: u64, ends: &[State; MAX_JOINTS]| match sess
                .follower_rate(f, s, (tick + len, tick + max_len), ends)
            {
                Some((b2, l2)) => f64::from(bits + b2) / (len + l2) as f64,
                None => f64::from(bits) / len as f64,
            };
        let len = u64::from(row.ticks[0]);
        let picked = two_rows(&mut f, row.bit_len(&sess.cfg), len, &ends);
        // The cheapest rows by their own rate, as the scan tries them.
        let mut cands = tried_rows(&sess, &mut f, s, &lens);
        cands.sort_by(|a, b| a.1.total_cmp(&b.1).then(b.0.cmp(&a.0)));
        assert!(cands.len() > p.lookahead, "{} rows pass", cands.len());
        for (l, _, c) in cands.iter().take(p.lookahead) {
            let r = two_rows(&mut f, c.bits, *l, &c.ends);
            assert!(
                picked * (1.0 - FOLLOW_MARGIN) <= r,
                "row of {l} ticks: {r} under the pick's {picked} by more than the margin"
            );
        }
        // Here the pick is not the greedy one (the cheapest by its own
        // rate ends where the next row costs more).
        assert_ne!(len, cands[0].0, "the greedy row");
        // And it decodes within tol.
        let e = decoded_error(&traj, &sess, &[row]);
        assert!(e <= p.tol, "decoded error {e}");
    }

    /// The current row's longest span, its window's end sample (set on
    /// `f`) and the geometric candidate lengths (no switch points).
    fn row_window(sess: &Session, f: &mut Fitter<'_>, s: Samples<'_>) -> (u64, usize, Lengths) {
        let max_len = sess.max_len();
        let win_hi = sess.end_sample(s.t, max_len);
        f.window_hi = win_hi;
        let lens = Lengths {
            geo: super::super::super::session::geometric_lengths(max_len),
            kinks: Vec::new(),
        };
        (max_len, win_hi, lens)
    }

    /// The lengths the row scan tries and their rates \[bits per tick\].
    fn tried_rates(
        sess: &Session,
        f: &mut Fitter<'_>,
        s: Samples<'_>,
        lens: &Lengths,
    ) -> Vec<(u64, f64)> {
        let rows = tried_rows(sess, f, s, lens);
        rows.into_iter().map(|(l, r, _)| (l, r)).collect()
    }

    /// The rows the scan tries that pass: length, rate \[bits per tick\]
    /// and the row (up to three failures in a row).
    fn tried_rows(
        sess: &Session,
        f: &mut Fitter<'_>,
        s: Samples<'_>,
        lens: &Lengths,
    ) -> Vec<(u64, f64, RowChoice)> {
        let mut out = Vec::new();
        let mut fails = 0;
        for &other in &lens.geo {
            match sess.try_row(f, s, other) {
                Some(c) => {
                    fails = 0;
                    out.push((other, f64::from(c.bits) / other as f64, c));
                }
                None => {
                    fails += 1;
                    if fails >= MAX_FAILS {
                        break;
                    }
                }
            }
        }
        out
    }
}
