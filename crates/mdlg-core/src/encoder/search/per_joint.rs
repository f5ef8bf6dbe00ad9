//! Per-joint spans ([`Spans::PerJoint`](crate::encoder::Spans::PerJoint)):
//! each member joint in turn takes the span that costs it the fewest bits
//! per tick, judged together with the best segment that would follow it
//! ([`EncoderParams::lookahead`](crate::encoder::EncoderParams::lookahead));
//! a span equal to the previous member's costs one bit.

use super::super::fit::{Choice, Fitter, Interval};
use super::super::params::EncodeError;
use super::super::session::{cheapest_rate, kink_ticks, Lengths, Samples, Session, MAX_FAILS};
use crate::poly::State;
use crate::stream::{member_iter, span_len, Row, MAX_JOINTS};
use alloc::vec::Vec;

/// Bits each later member of a row is left at first (a block of a few
/// terms) while a member chooses its span; doubled on each retry of a row
/// whose last members found no room.
const MEMBER_RESERVE_BITS: u32 = 48;

/// A member's passing segment: bits per tick, span, bits (span code
/// included) and the block.
#[derive(Clone, Copy)]
struct Passing {
    rate: f64,
    len: u32,
    bits: u32,
    choice: Choice,
}

impl Session {
    /// The per-joint row at the current tick and the joints' end states.
    /// A row must fit [`PLAIN_ROW_BITS`](super::PLAIN_ROW_BITS): each member leaves room for the
    /// ones after it, more room on a retry.
    pub(in crate::encoder) fn per_joint_row(
        &self,
        fitter: &mut Fitter<'_>,
        s: Samples<'_>,
        lens: &Lengths,
    ) -> Result<(Row, [State; MAX_JOINTS]), EncodeError> {
        let members = self.sched.members();
        let mut row = Row {
            members,
            ..Row::default()
        };
        let mut ends = self.state;
        let mut reserve = MEMBER_RESERVE_BITS;
        let n_members = member_iter(members, self.cfg.joints).count() as u32;
        loop {
            match self.joint_segments(fitter, s, lens, reserve, (&mut row, &mut ends)) {
                Ok(()) => return Ok((row, ends)),
                // No room left to give: the failing joint cannot be
                // encoded even alone in the row.
                Err(e) if n_members <= 1 || reserve * (n_members - 1) >= self.row_budget() => {
                    return Err(e)
                }
                Err(_) => reserve *= 2,
            }
        }
    }

    /// Chooses each member joint's span and block in turn, leaving
    /// `reserve` bits for each member after it.
    fn joint_segments(
        &self,
        fitter: &mut Fitter<'_>,
        s: Samples<'_>,
        lens: &Lengths,
        reserve: u32,
        (row, ends): (&mut Row, &mut [State; MAX_JOINTS]),
    ) -> Result<(), EncodeError> {
        let tick = self.tick();
        let max_len = self.max_len();
        let members = row.members;
        let mut left = member_iter(members, self.cfg.joints).count() as u32;
        let mut prev_span: Option<u32> = None;
        let mut row_bits = 0u32;
        for j in member_iter(members, self.cfg.joints) {
            left -= 1;
            let budget = self.row_budget().saturating_sub(reserve * left);
            let room = budget.saturating_sub(row_bits);
            let mut passing = self.passing(fitter, s, lens, j, prev_span, room);
            // Lowest rate first; among equal rates the longest.
            passing.sort_by(|a, b| a.rate.total_cmp(&b.rate).then(b.len.cmp(&a.len)));
            let la = self.p.lookahead;
            let best = if la > 1 && passing.len() > 1 {
                // The few cheapest by rate, judged with the best segment
                // that would follow each (within this row's window).
                let mut pick = None;
                let mut best_rate = f64::INFINITY;
                for cand in passing.iter().take(la) {
                    let from = tick + u64::from(cand.len);
                    let next =
                        self.solo_rate(fitter, s, j, (from, tick + max_len), cand.choice.end);
                    let rate = match next {
                        Some((b2, l2)) => f64::from(cand.bits + b2) / f64::from(cand.len + l2),
                        None => f64::from(cand.bits) / f64::from(cand.len),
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
            let Some(p) = best else {
                return Err(EncodeError::Unencodable { joint: j, tick });
            };
            row.ticks[j] = p.len;
            row.blocks[j] = p.choice.block;
            ends[j] = p.choice.end;
            row_bits += p.bits;
            prev_span = Some(p.len);
        }
        Ok(())
    }

    /// Joint `j`'s passing segments from the current tick over the
    /// candidate lengths (the row's, the joint's own switch points and the
    /// previous member's span), each within `room` bits.
    fn passing(
        &self,
        fitter: &mut Fitter<'_>,
        s: Samples<'_>,
        lens: &Lengths,
        j: usize,
        prev_span: Option<u32>,
        room: u32,
    ) -> Vec<Passing> {
        let tick = self.tick();
        let max_len = self.max_len();
        let lo = self.first_sample(s.t, tick);
        let win_hi = fitter.window_hi;
        let mut cands: Vec<u64> = Vec::new();
        cands.extend_from_slice(&lens.geo);
        cands.extend_from_slice(&lens.kinks);
        let col = [&s.q[j][lo..win_hi]];
        for k in kink_ticks(&s.t[lo..win_hi], &col, self.t0, self.cfg.tick()) {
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
        let mut passing = Vec::new();
        let mut fails = 0;
        for &len in &cands {
            let span = self.row_samples(s.t, tick, len);
            let c = fitter.best_block(&s.q[j], span.from(self.state[j]));
            // A row must fit one frame.
            match c.map(|c| (c, c.bits + span_len(&self.cfg, len as u32, prev_span))) {
                Some((choice, bits)) if bits <= room => {
                    fails = 0;
                    passing.push(Passing {
                        rate: f64::from(bits) / len as f64,
                        len: len as u32,
                        bits,
                        choice,
                    });
                }
                _ => {
                    fails += 1;
                    if fails >= MAX_FAILS {
                        break;
                    }
                }
            }
        }
        passing
    }

    /// The cheapest-rate segment (bits, ticks) of joint `j` from tick
    /// `from` with state `st`, ending no later than `limit` (no samples
    /// beyond it are used).
    fn solo_rate(
        &self,
        fitter: &mut Fitter<'_>,
        s: Samples<'_>,
        j: usize,
        (from, limit): (u64, u64),
        st: State,
    ) -> Option<(u32, u32)> {
        if from >= limit {
            return None;
        }
        // The follower's rate is an estimate: unwarped blocks only.
        fitter.try_warps = false;
        let best = cheapest_rate(limit - from, |len| {
            let iv: Interval = self.row_samples(s.t, from, len).from(st);
            let c = fitter.best_block(&s.q[j], iv)?;
            Some(c.bits + span_len(&self.cfg, len as u32, None))
        });
        fitter.try_warps = true;
        best.map(|(b, l)| (b, l as u32))
    }
}

#[cfg(test)]
mod tests {
    use super::super::super::session::geometric_lengths;
    use super::super::super::test_util::{decoded_error, move_, sampled, session};
    use super::super::super::{EncoderParams, Spans};
    use super::*;

    #[test]
    fn joints_that_move_apart_take_spans_of_their_own_within_tol() {
        // Joint 0 moves for 0.2 s then rests; joint 1 moves for 0.7 s.
        let traj = sampled(900, 2, |j, t| {
            if j == 0 {
                move_(t, 0.2, 0.5)
            } else {
                move_(t, 0.7, -0.9)
            }
        });
        let p = EncoderParams {
            tol: 1e-5,
            spans: Spans::PerJoint,
            ..EncoderParams::DEFAULT
        };
        let (sess, s) = session(&traj, &p);
        let mut f = Fitter::new(sess.cfg, &p, s.t, Default::default());
        let max_len = sess.max_len();
        f.window_hi = sess.end_sample(s.t, max_len);
        let lens = Lengths {
            geo: geometric_lengths(max_len),
            kinks: Vec::new(),
        };
        let (row, _) = sess.per_joint_row(&mut f, s, &lens).unwrap();
        assert_ne!(row.ticks[0], row.ticks[1], "{:?}", &row.ticks[..2]);
        assert!(row.bit_len(&sess.cfg) <= sess.row_budget());
        let e = decoded_error(&traj, &sess, &[row]);
        assert!(e <= p.tol, "decoded error {e}");
    }
}
