//! The bounded-delay driver: [`OnlineEncoder`] runs the same
//! [`Session`] as [`encode`](super::encode) as samples arrive.

use super::params::{EncodeError, EncoderParams};
use super::session::{Session, START_FIT_SAMPLES};
use super::Encoded;
use crate::stream::{Row, StartRecord};
use crate::trajectory::Trajectory;
use alloc::vec::Vec;

/// Input time slack \[s\] when deciding whether a row's look-ahead has
/// arrived (sample times carry rounding from their source).
const ARRIVAL_EPS: f64 = 1e-9;

/// Encodes samples as they arrive. Each [`OnlineEncoder::push`] may emit
/// rows; a row is emitted once `max_ticks` ticks of input beyond its start
/// are available (the bounded delay), and [`OnlineEncoder::finish`] flushes.
/// The rows equal those of [`encode`](super::encode) on the whole trajectory
/// with [`EncoderParams::smooth_segments`] off (judging a trajectory smooth
/// takes all of it, so the online encoder keeps the given limits). The
/// start record, with the start velocities fitted to the first 16 samples,
/// exists from the 16th sample on.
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
    /// rows equal those of [`encode`](super::encode).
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
        // The start record's velocities are fitted to the first samples.
        if self.times.len() < START_FIT_SAMPLES {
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
        let max_ticks = u64::from(self.p.max_ticks);
        let res = steps(s, (&self.times, &self.q), |s| {
            t + ARRIVAL_EPS >= s.knot(s.tick() + max_ticks) + s.late()
        });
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
        let res = steps(s, (&self.times, &self.q), |_| true);
        self.drain(out);
        res?;
        Ok(self.session.take().expect("session exists").finish())
    }
}

/// Emits rows while `more(session)` holds and the stream is not complete;
/// stops at the first error (the rows before it stay emitted).
fn steps(
    s: &mut Session,
    (t, q): (&[f64], &[Vec<f64>]),
    more: impl Fn(&Session) -> bool,
) -> Result<(), EncodeError> {
    while more(s) {
        if !s.step(t, q)? {
            break;
        }
    }
    Ok(())
}
