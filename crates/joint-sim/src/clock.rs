//! The joint's local clock disciplined by the master's time-sync messages.
//!
//! A joint's oscillator runs at `1 + drift` of the master's rate. Each sync
//! message carries the master's time when it was sent; the joint pairs it
//! with its local time of receipt. The estimate of master time is a line
//! through the last anchor with a slope (rate) learned from successive syncs;
//! the phase is corrected by half the prediction error per sync and the rate
//! by a low-passed two-point estimate, so delivery jitter does not jump the
//! playback. All joints see each sync frame at the same instant (within
//! their receive delays), so they agree with one another far better than
//! with the master; the constant transport delay of the sync frame is a
//! common offset, which the master removes by stamping the frame with its
//! expected delivery time.

/// Sync state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyncClock {
    anchor_local: f64,
    anchor_master: f64,
    rate: f64,
    synced: bool,
    /// Last prediction error [µs].
    last_error_us: f64,
}

impl Default for SyncClock {
    fn default() -> Self {
        Self::new()
    }
}

const PHASE_GAIN: f64 = 0.5;
const RATE_GAIN: f64 = 0.2;

impl SyncClock {
    /// A clock that reads local time until the first sync.
    pub fn new() -> Self {
        Self {
            anchor_local: 0.0,
            anchor_master: 0.0,
            rate: 1.0,
            synced: false,
            last_error_us: 0.0,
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

    /// The last sync's prediction error (master − predicted) [µs].
    pub fn last_error_us(&self) -> f64 {
        self.last_error_us
    }

    /// Master time [µs] at local time `local_us`.
    pub fn master_us(&self, local_us: u64) -> f64 {
        if !self.synced {
            return local_us as f64;
        }
        self.anchor_master + (local_us as f64 - self.anchor_local) * self.rate
    }

    /// A sync message with master time `master_us` received at `local_us`.
    pub fn sync(&mut self, master_us: u64, local_us: u64) {
        let (m, l) = (master_us as f64, local_us as f64);
        if !self.synced {
            self.anchor_local = l;
            self.anchor_master = m;
            self.synced = true;
            return;
        }
        let dl = l - self.anchor_local;
        if dl.is_nan() || dl <= 0.0 {
            return;
        }
        let predicted = self.master_us(local_us);
        let err = m - predicted;
        self.last_error_us = err;
        // Two-point rate through the old anchor, low-passed and bounded to
        // ±1000 ppm (no crystal is worse; a wild sync cannot run away).
        let measured = (m - self.anchor_master) / dl;
        let r = self.rate + RATE_GAIN * (measured - self.rate);
        self.rate = r.clamp(0.999, 1.001);
        self.anchor_local = l;
        self.anchor_master = predicted + PHASE_GAIN * err;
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
                let master = k * 10_000; // a sync every 10 ms
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                let jitter = f64::from((x >> 16) % 11) - 5.0; // ±5 µs delivery jitter
                let local = ((master as f64) * (1.0 + drift_ppm * 1e-6) + 70.0 + jitter) as u64;
                if k > 100 {
                    // Between syncs: predict the master time 5 ms later.
                    let l_mid = local + 5_000;
                    let m_mid = (l_mid as f64 - 70.0) / (1.0 + drift_ppm * 1e-6);
                    worst = worst.max((c.master_us(l_mid) - m_mid).abs());
                }
                c.sync(master, local);
            }
            assert!(worst < 10.0, "{drift_ppm} ppm: {worst} µs");
        }
    }
}
