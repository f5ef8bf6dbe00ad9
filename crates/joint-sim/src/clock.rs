//! The joint's local clock disciplined by the master's time-sync messages.
//!
//! A joint's oscillator runs at `1 + drift` of the master's rate. Each sync
//! message carries the master's time at which it expects the frame to be
//! delivered; the joint pairs it with its local time of receipt. A frame can
//! only come late (queued behind another frame, or losing arbitration),
//! never early, so every sample lies on or below the true line
//! `master = r·local + c`. The clock keeps the last [`WINDOW`] samples and
//! fits the line that lies above all of them with the least total gap (the
//! linear-programming skew estimator of network clock sync: the best line
//! is an edge of the samples' upper hull), with the rate bounded to ±1000
//! ppm; the rate is that slope low-passed from sync to sync, the offset the
//! upper envelope (least-delayed sample) under it. A delayed sync then only
//! matters if every sync of the window is delayed: the error floor is the
//! least delay in the window. All joints
//! see each sync frame at the same instant (within their receive delays),
//! so they agree with one another even better than with the master.

/// Sync samples kept.
pub const WINDOW: usize = 16;
/// Low-pass gain of the rate estimate per sync.
const RATE_GAIN: f64 = 0.2;

/// Sync state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyncClock {
    samples: [(f64, f64); WINDOW],
    len: usize,
    head: usize,
    rate: f64,
    offset: f64,
    fitted: bool,
    synced: bool,
    /// Last prediction error \[ns\].
    last_error_ns: f64,
    /// Local time of the newest sample \[ns\] (its `samples` entry as an
    /// integer).
    newest_local_ns: u64,
}

impl Default for SyncClock {
    fn default() -> Self {
        Self::new()
    }
}

impl SyncClock {
    /// A clock that reads local time until the first sync.
    pub fn new() -> Self {
        Self {
            samples: [(0.0, 0.0); WINDOW],
            len: 0,
            head: 0,
            rate: 1.0,
            offset: 0.0,
            fitted: false,
            synced: false,
            last_error_ns: 0.0,
            newest_local_ns: 0,
        }
    }

    /// Whether a sync has been received.
    pub fn synced(&self) -> bool {
        self.synced
    }

    /// The estimated master rate relative to the local oscillator.
    pub fn rate(&self) -> f64 {
        self.rate
    }

    /// The last sync's prediction error (master − predicted) \[ns\].
    pub fn last_error_ns(&self) -> f64 {
        self.last_error_ns
    }

    /// Master time \[ns\] at local time `local_ns`.
    pub fn master_ns(&self, local_ns: u64) -> f64 {
        if !self.synced {
            return local_ns as f64;
        }
        // Relative to the newest sample keeps the products small; the
        // difference is taken in integers (exact, as the f64 one was for
        // any time below 2⁵³ ns), one f64 operation fewer per tick.
        let d = local_ns.wrapping_sub(self.newest_local_ns) as i64;
        d as f64 * self.rate + self.offset
    }

    fn sample(&self, i: usize) -> (f64, f64) {
        // i = 0 is the oldest.
        self.samples[(self.head + WINDOW - self.len + i) % WINDOW]
    }

    /// A sync message with master time `master_ns` received at `local_ns`.
    pub fn sync(&mut self, master_ns: u64, local_ns: u64) {
        let (m, l) = (master_ns as f64, local_ns as f64);
        if self.synced {
            let (lp, _) = self.samples[(self.head + WINDOW - 1) % WINDOW];
            if l.is_nan() || l <= lp {
                return;
            }
            self.last_error_ns = m - self.master_ns(local_ns);
        }
        self.samples[self.head] = (l, m);
        self.newest_local_ns = local_ns;
        self.head = (self.head + 1) % WINDOW;
        self.len = (self.len + 1).min(WINDOW);
        self.synced = true;
        let (l0, _) = self.samples[(self.head + WINDOW - 1) % WINDOW];
        // The feasible lines with the least total gap are edges of the
        // samples' upper hull (Andrew's monotone chain; the samples are in
        // time order): O(n) for the hull, O(n) per edge for the gap.
        let mut hull = [0usize; WINDOW];
        let mut h = 0usize;
        for k in 0..self.len {
            let (lk, mk) = self.sample(k);
            while h >= 2 {
                let (l1, m1) = self.sample(hull[h - 2]);
                let (l2, m2) = self.sample(hull[h - 1]);
                // Drop the middle point unless it turns clockwise (stays above).
                if (l2 - l1) * (mk - m1) - (m2 - m1) * (lk - l1) >= 0.0 {
                    h -= 1;
                } else {
                    break;
                }
            }
            hull[h] = k;
            h += 1;
        }
        let mut fit: Option<(f64, f64, f64)> = None; // (gap, rate, offset at l0)
        for e in 1..h {
            let (la, ma) = self.sample(hull[e - 1]);
            let (lb, mb) = self.sample(hull[e]);
            if lb - la < 1e6 {
                continue;
            }
            let r = (mb - ma) / (lb - la);
            if !(0.999..=1.001).contains(&r) {
                continue;
            }
            let gap: f64 = (0..self.len)
                .map(|k| {
                    let (lk, mk) = self.sample(k);
                    ma + r * (lk - la) - mk
                })
                .sum();
            if fit.is_none_or(|f| gap < f.0) {
                fit = Some((gap, r, ma + r * (l0 - la)));
            }
        }
        if let Some((_, r, _)) = fit {
            // The hull edge's slope is noisy when its two samples are close:
            // low-pass it (the drift of a crystal changes slowly).
            self.rate = if self.fitted {
                self.rate + RATE_GAIN * (r - self.rate)
            } else {
                r
            };
            self.fitted = true;
        }
        // Offset: the upper envelope (least-delayed sample) under that rate.
        let r = self.rate;
        self.offset = (0..self.len)
            .map(|i| {
                let (li, mi) = self.sample(i);
                mi + (l0 - li) * r
            })
            .fold(f64::NEG_INFINITY, f64::max);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracks_200_ppm_drift_within_a_few_microseconds() {
        for drift_ppm in [-200.0f64, 0.0, 200.0] {
            let mut c = SyncClock::new();
            let mut worst = 0.0f64;
            let mut x = 12345u32;
            for k in 0..500u64 {
                let master = k * 10_000_000; // a sync every 10 ms [ns]
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                // Delivery only ever late: 0 … 10 µs beyond the stamp.
                let late = f64::from((x >> 16) % 10_001);
                let local = ((master as f64 + late) * (1.0 + drift_ppm * 1e-6)) as u64;
                if k > 100 {
                    // Settled (1 s); between syncs: 5 ms after this one.
                    let m_mid = master as f64 + 5e6;
                    let l_mid = (m_mid * (1.0 + drift_ppm * 1e-6)) as u64;
                    worst = worst.max((c.master_ns(l_mid) - m_mid).abs());
                }
                c.sync(master, local);
            }
            // The error floor is the least delay among the window's syncs.
            assert!(worst < 5_000.0, "{drift_ppm} ppm: {worst} ns");
        }
    }
}
