//! What the bus counts: load, per-identifier latency and deadline misses,
//! refused and lost frames, error frames, bus-off events.

/// Per-identifier counters.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct IdStats {
    /// Frames accepted into a transmit queue.
    pub queued: u64,
    /// Frames received on the bus (each counted once, however many nodes
    /// took it).
    pub sent: u64,
    /// Attempts destroyed by an error frame (each one retransmitted).
    pub error_frames: u64,
    /// Frames refused by a full transmit queue.
    pub refused: u64,
    /// Frames whose end of frame came after their deadline.
    pub deadline_misses: u64,
    /// Latency of each frame, from `send` to its end of frame \[ns\].
    pub latencies_ns: Vec<u64>,
}

/// Latency summary \[ns\].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Latency {
    /// Frames.
    pub count: usize,
    /// Minimum \[ns\].
    pub min: u64,
    /// Median \[ns\].
    pub median: u64,
    /// 99th percentile (nearest rank) \[ns\].
    pub p99: u64,
    /// Maximum \[ns\].
    pub max: u64,
}

impl IdStats {
    /// The latency summary, `None` before the first frame.
    pub fn latency(&self) -> Option<Latency> {
        if self.latencies_ns.is_empty() {
            return None;
        }
        let mut v = self.latencies_ns.clone();
        v.sort_unstable();
        let rank = |q: f64| v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Some(Latency {
            count: v.len(),
            min: v[0],
            median: rank(0.5),
            p99: rank(0.99),
            max: v[v.len() - 1],
        })
    }
}

/// Per-node counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NodeStats {
    /// Frames it sent that were received.
    pub tx_ok: u64,
    /// Its attempts destroyed by an error frame.
    pub tx_errors: u64,
    /// Frames its full transmit queue refused.
    pub refused: u64,
    /// Frames lost at its receiver (fault injection or a missed frame while
    /// error-passive).
    pub rx_lost: u64,
    /// Frames lost to its full receive queue.
    pub rx_overrun: u64,
    /// Times it went bus-off.
    pub bus_off: u64,
    /// Babble frames it put on the bus.
    pub babble: u64,
}

/// Per-identifier statistics: an 11-bit identifier's slot found by one
/// load (a map lookup twice per frame was a tenth of the emulator's cost).
#[derive(Debug, Clone)]
struct IdTable {
    /// `slot[id]`: 1 + the index of `id`'s entry in `stats`, 0 if none.
    slot: Vec<u16>,
    stats: Vec<(u16, IdStats)>,
}

impl IdTable {
    fn new() -> Self {
        Self {
            slot: vec![0; 1 << 11],
            stats: Vec::new(),
        }
    }

    fn entry(&mut self, id: u16) -> &mut IdStats {
        let i = usize::from(id & 0x7FF);
        if self.slot[i] == 0 {
            self.stats.push((id, IdStats::default()));
            self.slot[i] = self.stats.len() as u16;
        }
        &mut self.stats[usize::from(self.slot[i]) - 1].1
    }

    fn get(&self, id: u16) -> Option<&IdStats> {
        let k = *self.slot.get(usize::from(id))?;
        (k != 0).then(|| &self.stats[usize::from(k) - 1].1)
    }

    fn iter(&self) -> impl Iterator<Item = (u16, &IdStats)> {
        self.slot.iter().filter(|&&k| k != 0).map(|&k| {
            let (id, s) = &self.stats[usize::from(k) - 1];
            (*id, s)
        })
    }
}

impl PartialEq for IdTable {
    fn eq(&self, other: &Self) -> bool {
        self.iter().eq(other.iter())
    }
}

/// All metrics of one run.
#[derive(Clone, PartialEq)]
pub struct Metrics {
    bucket_ns: u64,
    busy_ns: Vec<u64>,
    last: LastBucket,
    ids: IdTable,
    /// Per node, by [`crate::NodeId`] index.
    pub nodes: Vec<NodeStats>,
    /// Frames received on the bus.
    pub frames: u64,
    /// Error frames.
    pub error_frames: u64,
}

impl core::fmt::Debug for Metrics {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Metrics")
            .field("bucket_ns", &self.bucket_ns)
            .field("busy_ns", &self.busy_ns)
            .field("ids", &self.ids)
            .field("nodes", &self.nodes)
            .field("frames", &self.frames)
            .field("error_frames", &self.error_frames)
            .finish()
    }
}

/// The load bucket that holds the end of the last busy span, so that the
/// next span inside it needs no division. A cache: any two compare equal
/// (and [`Metrics`]'s `Debug` leaves it out).
#[derive(Clone, Copy)]
struct LastBucket {
    /// Its start \[ns\]; `u64::MAX` before the first span (no span
    /// starts there and ends after it, so none hits).
    from_ns: u64,
    /// Its index in `busy_ns`.
    k: usize,
}

impl Default for LastBucket {
    fn default() -> Self {
        Self {
            from_ns: u64::MAX,
            k: 0,
        }
    }
}

impl PartialEq for LastBucket {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl Metrics {
    pub(crate) fn new(bucket_ns: u64) -> Self {
        Self {
            bucket_ns: bucket_ns.max(1),
            busy_ns: Vec::new(),
            last: LastBucket::default(),
            ids: IdTable::new(),
            nodes: Vec::new(),
            frames: 0,
            error_frames: 0,
        }
    }

    pub(crate) fn add_node(&mut self) {
        self.nodes.push(NodeStats::default());
    }

    pub(crate) fn queued(&mut self, id: u16) {
        self.ids.entry(id).queued += 1;
    }

    pub(crate) fn refused(&mut self, node: usize, id: u16) {
        self.ids.entry(id).refused += 1;
        self.nodes[node].refused += 1;
    }

    pub(crate) fn rx_lost(&mut self, node: usize) {
        self.nodes[node].rx_lost += 1;
    }

    pub(crate) fn rx_overrun(&mut self, node: usize) {
        self.nodes[node].rx_overrun += 1;
    }

    pub(crate) fn bus_off(&mut self, node: usize) {
        self.nodes[node].bus_off += 1;
    }

    pub(crate) fn error_frame(&mut self, node: usize, id: u16) {
        self.error_frames += 1;
        self.nodes[node].tx_errors += 1;
        self.ids.entry(id).error_frames += 1;
    }

    pub(crate) fn delivered(
        &mut self,
        node: usize,
        id: u16,
        latency_ns: u64,
        missed: bool,
        babble: bool,
    ) {
        self.frames += 1;
        if babble {
            self.nodes[node].babble += 1;
        } else {
            self.nodes[node].tx_ok += 1;
        }
        let s = self.ids.entry(id);
        s.sent += 1;
        if !babble {
            s.latencies_ns.push(latency_ns);
        }
        s.deadline_misses += u64::from(missed);
    }

    /// Marks `[start, end)` busy.
    pub(crate) fn busy(&mut self, start: u64, end: u64) {
        let LastBucket { from_ns, k } = self.last;
        if start >= from_ns && end > start && end - from_ns <= self.bucket_ns {
            // Within the bucket of the previous frame's end (most frames):
            // no division.
            self.busy_ns[k] += end - start;
            return;
        }
        self.busy_slow(start, end);
        if end > 0 {
            let k = ((end - 1) / self.bucket_ns) as usize;
            self.last = LastBucket {
                from_ns: k as u64 * self.bucket_ns,
                k,
            };
        }
    }

    fn busy_slow(&mut self, start: u64, end: u64) {
        let b = self.bucket_ns;
        let last = ((end.saturating_sub(1)) / b) as usize;
        if self.busy_ns.len() <= last {
            self.busy_ns.resize(last + 1, 0);
        }
        let mut t = start;
        while t < end {
            let k = (t / b) as usize;
            let edge = ((k as u64) + 1) * b;
            let e = end.min(edge);
            self.busy_ns[k] += e - t;
            t = e;
        }
    }

    /// Width of one load bucket \[ns\].
    pub fn bucket_ns(&self) -> u64 {
        self.bucket_ns
    }

    /// Busy time per bucket \[ns\], bucket `k` covering `[k·w, (k+1)·w)`.
    pub fn busy_per_bucket(&self) -> &[u64] {
        &self.busy_ns
    }

    /// Bus load [%] over a sliding window of `window` buckets, one value
    /// per bucket end (the first `window − 1` values average what exists).
    pub fn load_pct(&self, window: usize) -> Vec<f64> {
        let w = window.max(1);
        let mut out = Vec::with_capacity(self.busy_ns.len());
        let mut sum = 0u64;
        for k in 0..self.busy_ns.len() {
            sum += self.busy_ns[k];
            if k >= w {
                sum -= self.busy_ns[k - w];
            }
            let n = (k + 1).min(w) as u64;
            out.push(100.0 * sum as f64 / (n * self.bucket_ns) as f64);
        }
        out
    }

    /// Mean bus load [%] over `[0, until_ns)`.
    pub fn mean_load_pct(&self, until_ns: u64) -> f64 {
        if until_ns == 0 {
            return 0.0;
        }
        let busy: u64 = self.busy_ns.iter().sum();
        100.0 * busy as f64 / until_ns as f64
    }

    /// Deadline misses over all identifiers.
    pub fn deadline_misses(&self) -> u64 {
        self.ids().map(|(_, s)| s.deadline_misses).sum()
    }

    /// One identifier's statistics, if it was ever queued.
    pub fn id(&self, id: u16) -> Option<&IdStats> {
        self.ids.get(id)
    }

    /// Every identifier's statistics, by identifier.
    pub fn ids(&self) -> impl Iterator<Item = (u16, &IdStats)> {
        self.ids.iter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn busy_spans_count_the_same_with_and_without_the_bucket_cache() {
        for bucket in [1, 7, 1_000, 1_000_000] {
            let (mut cached, mut plain) = (Metrics::new(bucket), Metrics::new(bucket));
            let mut x = 0x9E37_79B9_7F4A_7C15u64;
            let mut t = 0u64;
            for _ in 0..5_000 {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                // Mostly short spans inside a bucket, some across edges,
                // some that start earlier than the last one ended.
                let start = match x % 8 {
                    0 => t.saturating_sub(x % (3 * bucket + 1)),
                    _ => t + (x >> 8) % (bucket / 2 + 2),
                };
                let end = start + 1 + (x >> 20) % (bucket + bucket / 3 + 1);
                cached.busy(start, end);
                plain.busy_slow(start, end);
                t = end;
            }
            assert_eq!(
                cached.busy_per_bucket(),
                plain.busy_per_bucket(),
                "{bucket}"
            );
        }
    }
}
