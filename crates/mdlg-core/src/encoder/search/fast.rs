//! The fast search ([`Effort::Fast`](crate::encoder::Effort::Fast)):
//! shared spans, a local search from the previous row's span.

use super::super::fit::Fitter;
use super::super::params::EncodeError;
use super::super::session::{RowChoice, Samples, Session};
use crate::poly::State;
use crate::stream::{Row, MAX_JOINTS};

impl Session {
    /// [`Effort::Fast`](crate::encoder::Effort::Fast): shared spans; a local search for the fewest bits
    /// per tick from the previous row's span (rows tend to be alike): halve
    /// until a row passes, then step 25 % longer while the rate falls, or
    /// else 20 % shorter while it falls. Three to five row fits instead of
    /// the full search's sixty-odd, and no switch-point scan.
    pub(in crate::encoder) fn fast_row(
        &self,
        fitter: &mut Fitter<'_>,
        s: Samples<'_>,
        max_len: u64,
    ) -> Result<(Row, [State; MAX_JOINTS]), EncodeError> {
        let mut best: Option<(f64, RowChoice)> = None;
        let guess = self.last_len.clamp(1, max_len);
        // Bits per tick of the row of span `len` (None: no such row).
        let mut rate = |fitter: &mut Fitter<'_>, len: u64| -> Option<f64> {
            let c = self.try_row(fitter, s, len)?;
            let r = f64::from(c.bits) / len as f64;
            if best.as_ref().is_none_or(|b| r <= b.0) {
                best = Some((r, c));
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
            return Err(self.unencodable(fitter, s));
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
            Some((_, c)) => Ok((c.row, c.ends)),
            None => Err(self.unencodable(fitter, s)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::super::test_util::{decoded_error, move_, sampled, session};
    use super::super::super::{Effort, EncoderParams};

    #[test]
    fn fast_rows_chain_to_the_end_within_tol() {
        let traj = sampled(1200, 3, |j, t| move_(t, 1.1, 0.3 + 0.3 * j as f64));
        let p = EncoderParams {
            tol: 1e-5,
            effort: Effort::Fast,
            ..EncoderParams::DEFAULT
        };
        let (mut sess, s) = session(&traj, &p);
        let mut rows = 0;
        while sess.step(s.t, s.q).unwrap() {
            rows += 1;
            assert!(rows < 1200, "every row advances");
        }
        assert!(sess
            .rows
            .iter()
            .all(|r| r.law.is_none() && r.bit_len(&sess.cfg) <= 480));
        let e = decoded_error(&traj, &sess, &sess.rows);
        assert!(e <= p.tol, "decoded error {e}");
        // A local search: a handful of rows for one smooth move.
        assert!(rows <= 40, "{rows} rows");
    }
}
