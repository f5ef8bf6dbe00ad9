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
    /// (local, master) \[ns\] of the last syncs, in arrival order.
    samples: [(u64, u64); WINDOW],
    len: usize,
    head: usize,
    rate: f64,
    offset: f64,
    fitted: bool,
    synced: bool,
    /// Last prediction error \[ns\].
    last_error_ns: f64,
    /// Local time of the newest sample \[ns\].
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
            samples: [(0, 0); WINDOW],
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

    /// Sample `i` (0 is the oldest) relative to the oldest, \[ns\].
    fn rel(&self, i: usize) -> (i128, i128) {
        let (l0, m0) = self.sample(0);
        let (l, m) = self.sample(i);
        (
            i128::from(l) - i128::from(l0),
            i128::from(m) - i128::from(m0),
        )
    }

    /// Every sample relative to the oldest in i64 into `out`; false (and
    /// `out` unspecified) if one does not fit.
    fn rel64(&self, out: &mut [(i64, i64); WINDOW]) -> bool {
        let (l0, m0) = self.sample(0);
        for (i, o) in out[..self.len].iter_mut().enumerate() {
            let (l, m) = self.sample(i);
            let dl = i64::try_from(l.wrapping_sub(l0)).ok().filter(|_| l >= l0);
            let dm = if m >= m0 {
                i64::try_from(m - m0).ok()
            } else {
                i64::try_from(m0 - m).ok().map(|d| -d)
            };
            match (dl, dm) {
                (Some(a), Some(b)) => *o = (a, b),
                _ => return false,
            }
        }
        true
    }

    fn sample(&self, i: usize) -> (u64, u64) {
        self.samples[(self.head + WINDOW - self.len + i) % WINDOW]
    }

    /// A sync message with master time `master_ns` received at `local_ns`.
    ///
    /// The hull and the choice of its edge are exact integer arithmetic
    /// (times relative to the oldest sample, products in i128): a joint's
    /// MCU does them without software f64, and only the chosen edge's
    /// slope and the offset are f64.
    pub fn sync(&mut self, master_ns: u64, local_ns: u64) {
        if self.synced {
            let (lp, _) = self.samples[(self.head + WINDOW - 1) % WINDOW];
            if local_ns <= lp {
                return;
            }
            self.last_error_ns = master_ns as f64 - self.master_ns(local_ns);
        }
        self.samples[self.head] = (local_ns, master_ns);
        self.newest_local_ns = local_ns;
        self.head = (self.head + 1) % WINDOW;
        self.len = (self.len + 1).min(WINDOW);
        self.synced = true;
        if self.len == 1 {
            // One sample: no edge to fit, and the offset is its master
            // time (what the fit below computes for it, without it).
            self.offset = master_ns as f64;
            return;
        }
        // The feasible lines with the least total gap are edges of the
        // samples' upper hull (Andrew's monotone chain; the samples are in
        // time order): O(n) for the hull, O(1) per edge for the gap from
        // the samples' sums.
        // Times relative to the oldest sample: in i64 whenever they fit
        // (always, unless a corrupt master time is 2⁶³ ns off), so that the
        // hull's products are 64 × 64 → 128-bit multiplies that cannot
        // overflow, which a Cortex-M does far cheaper than checked 128-bit
        // ones; in i128 otherwise.
        let mut p64 = [(0i64, 0i64); WINDOW];
        if self.rel64(&mut p64) {
            self.refit_narrow(&p64);
        } else {
            self.fit_wide();
        }
    }

    /// [`Self::sync`]'s fit from the samples relative to the oldest in i64
    /// (`p64`, from [`Self::rel64`]).
    fn refit_narrow(&mut self, p64: &[(i64, i64); WINDOW]) {
        let mut hull = [0usize; WINDOW];
        let h = upper_hull(&p64[..self.len], &mut hull, |a, b, c| {
            let d = |p: i64, q: i64| p.checked_sub(q);
            match (d(b.0, a.0), d(b.1, a.1), d(c.0, a.0), d(c.1, a.1)) {
                (Some(x1), Some(y1), Some(x2), Some(y2)) => {
                    i128::from(x1) * i128::from(y2) < i128::from(y1) * i128::from(x2)
                }
                _ => clockwise(
                    (a.0.into(), a.1.into()),
                    (b.0.into(), b.1.into()),
                    (c.0.into(), c.1.into()),
                ),
            }
        });
        let sum = |f: fn(&(i64, i64)) -> i64| {
            p64[..self.len]
                .iter()
                .map(|p| i128::from(f(p)))
                .sum::<i128>()
        };
        let (sum_l, sum_m) = (sum(|p| p.0), sum(|p| p.1));
        let at = |i: usize| -> (i128, i128) { (p64[i].0.into(), p64[i].1.into()) };
        self.fit_hull(&hull[..h], at, sum_l, sum_m);
    }

    /// [`Self::sync`]'s fit for samples whose relative times do not fit in
    /// i64 (a corrupt master time): the same, in checked i128.
    #[cold]
    fn fit_wide(&mut self) {
        let mut p128 = [(0i128, 0i128); WINDOW];
        for (k, r) in p128[..self.len].iter_mut().enumerate() {
            *r = self.rel(k);
        }
        let mut hull = [0usize; WINDOW];
        let h = upper_hull(&p128[..self.len], &mut hull, |a, b, c| {
            clockwise(*a, *b, *c)
        });
        let sum_l = p128[..self.len].iter().map(|p| p.0).sum::<i128>();
        let sum_m = p128[..self.len].iter().map(|p| p.1).sum::<i128>();
        self.fit_hull(&hull[..h], |i| p128[i], sum_l, sum_m);
    }

    /// The rate from the best edge of the upper hull `hull` (indices of
    /// samples `at` gives relative to the oldest, whose sums are `sum_l`,
    /// `sum_m`), then the offset.
    fn fit_hull(
        &mut self,
        hull: &[usize],
        at: impl Fn(usize) -> (i128, i128),
        sum_l: i128,
        sum_m: i128,
    ) {
        let h = hull.len();
        let n = self.len as i128;
        // (gap·span, span, rise) of the best edge: the line through it lies
        // on or above every sample, and its total gap Σ (line − m) is
        // n·ma − Σm + (rise/span)·(Σl − n·la).
        let mut best: Option<(i128, i128, i128)> = None;
        for e in 1..h {
            let (la, ma) = at(hull[e - 1]);
            let (lb, mb) = at(hull[e]);
            let (span, rise) = (lb - la, mb - ma);
            // At least 1 ms apart, and a rate within ±1000 ppm.
            let in_range = match (
                rise.checked_mul(1000),
                span.checked_mul(999),
                span.checked_mul(1001),
            ) {
                (Some(r), Some(lo), Some(hi)) => (lo..=hi).contains(&r),
                _ => false,
            };
            if span < 1_000_000 || !in_range {
                continue;
            }
            let Some(g) = (n * ma - sum_m).checked_mul(span).and_then(|a| {
                rise.checked_mul(sum_l - n * la)
                    .and_then(|b| a.checked_add(b))
            }) else {
                continue;
            };
            let better = match best {
                None => true,
                // g/span < bg/bspan, both spans positive.
                Some((bg, bspan, _)) => match (g.checked_mul(bspan), bg.checked_mul(span)) {
                    (Some(x), Some(y)) => x < y,
                    _ => (g as f64 / span as f64) < (bg as f64 / bspan as f64),
                },
            };
            if better {
                best = Some((g, span, rise));
            }
        }
        if let Some((_, span, rise)) = best {
            let r = rise as f64 / span as f64;
            // The hull edge's slope is noisy when its two samples are close:
            // low-pass it (the drift of a crystal changes slowly).
            self.rate = if self.fitted {
                self.rate + RATE_GAIN * (r - self.rate)
            } else {
                r
            };
            self.fitted = true;
        }
        // Offset: the upper envelope (least-delayed sample) under that rate,
        // at the newest sample's local time. `m − r·l` is greatest at a
        // vertex of the upper hull, so only those are evaluated.
        // Relative to the newest sample (the differences in integers: one
        // u64 → f64 conversion in all instead of two per vertex).
        let r = self.rate;
        let (ln, mn) = self.sample(self.len - 1);
        let best = hull[..h]
            .iter()
            .map(|&i| {
                let (li, mi) = self.sample(i);
                let dm = if mi >= mn {
                    (mi - mn) as f64
                } else {
                    -((mn - mi) as f64)
                };
                dm + (ln - li) as f64 * r
            })
            .fold(f64::NEG_INFINITY, f64::max);
        self.offset = mn as f64 + best;
    }
}

/// The upper hull of points in increasing first coordinate (Andrew's
/// monotone chain): their indices into `hull`, returning how many;
/// `turns(a, b, c)`: `b` lies strictly above the chord `a–c`.
fn upper_hull<T>(p: &[T], hull: &mut [usize; WINDOW], turns: impl Fn(&T, &T, &T) -> bool) -> usize {
    let mut h = 0usize;
    for k in 0..p.len() {
        // Drop the middle point unless it stays above.
        while h >= 2 && !turns(&p[hull[h - 2]], &p[hull[h - 1]], &p[k]) {
            h -= 1;
        }
        hull[h] = k;
        h += 1;
    }
    h
}

/// Whether `a → b → c` turns clockwise (`b` lies strictly above the chord
/// `a–c`): exact in i128, and in f64 for differences so large (beyond 2⁶³
/// ns apart, from a corrupt master time) that the products overflow.
fn clockwise(a: (i128, i128), b: (i128, i128), c: (i128, i128)) -> bool {
    let (x1, y1, x2, y2) = (b.0 - a.0, b.1 - a.1, c.0 - a.0, c.1 - a.1);
    match (x1.checked_mul(y2), y1.checked_mul(x2)) {
        (Some(p), Some(q)) => p < q,
        _ => (x1 as f64) * (y2 as f64) < (y1 as f64) * (x2 as f64),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first sync sets the offset to its master time, as the fit does
    /// for one sample (which its shortcut skips): the same clock either way.
    #[test]
    fn one_sample_gives_the_fits_offset() {
        for (m, l) in [
            (0u64, 0u64),
            (1_000_000, 123),
            (u64::MAX / 3, 77_000_000_001),
        ] {
            let mut c = SyncClock::new();
            c.sync(m, l);
            let mut fitted = SyncClock::new();
            fitted.samples[0] = (l, m);
            fitted.newest_local_ns = l;
            (fitted.head, fitted.len, fitted.synced) = (1, 1, true);
            let mut p64 = [(0i64, 0i64); WINDOW];
            assert!(fitted.rel64(&mut p64));
            fitted.refit_narrow(&p64);
            assert_eq!(c.offset.to_bits(), fitted.offset.to_bits());
            assert_eq!(c.rate.to_bits(), fitted.rate.to_bits());
            assert_eq!(c.master_ns(l + 5_000), fitted.master_ns(l + 5_000));
        }
    }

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

    /// Master times anywhere in u64 (a corrupt or hostile master) give a
    /// finite clock or none, never a panic or overflow.
    #[test]
    fn extreme_master_times_do_not_overflow() {
        let mut c = SyncClock::new();
        let mut x = 7u64;
        for k in 1..200u64 {
            x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
            let master = match k % 4 {
                0 => u64::MAX - k,
                1 => x,
                2 => k * 1_000_000,
                _ => x >> 1,
            };
            c.sync(master, k * 100_000_000);
            assert!(c.rate().is_finite());
            assert!(c.master_ns(k * 100_000_000 + 1).is_finite());
        }
    }

    /// On exact samples (no delay) the fit is exact: the edge chosen in
    /// integers has the master's rate.
    /// The 64-bit fit (every sync's) and the checked 128-bit one (for
    /// corrupt times) choose the same edge and offset on the same samples.
    #[test]
    fn the_narrow_and_wide_fits_agree() {
        let mut next = crate::xorshift(0x2545_f491_4f6c_dd1d);
        for _ in 0..200 {
            let mut c = SyncClock::new();
            let (mut local, mut master) = (next() % 1_000_000_000_000, next() % (1 << 50));
            let ppm = (next() % 400) as f64 - 200.0;
            for _ in 0..(1 + next() % 30) {
                let gap = 1_000_000 + next() % 1_000_000_000;
                local += gap;
                master += (gap as f64 * (1.0 + ppm * 1e-6)) as u64;
                // Up to 200 µs late.
                c.sync(master, local + next() % 200_000);
                // Both refit from the same state (each low-passes the rate
                // once more from it).
                let mut wide = c;
                wide.fit_wide();
                let mut narrow = c;
                let mut p64 = [(0i64, 0i64); WINDOW];
                assert!(narrow.rel64(&mut p64));
                narrow.refit_narrow(&p64);
                assert_eq!(narrow.rate.to_bits(), wide.rate.to_bits());
                assert_eq!(narrow.offset.to_bits(), wide.offset.to_bits());
            }
        }
    }

    #[test]
    fn exact_samples_give_the_exact_rate() {
        let mut c = SyncClock::new();
        for k in 0..40u64 {
            // 100 ppm fast master: master = 1.0001 · local.
            let local = 5_000_000_000 + k * 50_000_000;
            c.sync(local + local / 10_000, local);
        }
        assert!((c.rate() - 1.0001).abs() < 1e-9, "{}", c.rate());
        let l = 5_000_000_000 + 40 * 50_000_000;
        assert!((c.master_ns(l) - (l + l / 10_000) as f64).abs() < 2.0);
    }
}
