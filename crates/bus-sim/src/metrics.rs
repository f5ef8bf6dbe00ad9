//! What the bus counts: load, per-identifier latency and deadline misses,
//! refused and lost frames, error frames, bus-off events.

use std::collections::BTreeMap;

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

/// All metrics of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct Metrics {
    bucket_ns: u64,
    busy_ns: Vec<u64>,
    /// Per identifier.
    pub ids: BTreeMap<u16, IdStats>,
    /// Per node, by [`crate::NodeId`] index.
    pub nodes: Vec<NodeStats>,
    /// Frames received on the bus.
    pub frames: u64,
    /// Error frames.
    pub error_frames: u64,
}

impl Metrics {
    pub(crate) fn new(bucket_ns: u64) -> Self {
        Self {
            bucket_ns: bucket_ns.max(1),
            busy_ns: Vec::new(),
            ids: BTreeMap::new(),
            nodes: Vec::new(),
            frames: 0,
            error_frames: 0,
        }
    }

    pub(crate) fn add_node(&mut self) {
        self.nodes.push(NodeStats::default());
    }

    pub(crate) fn queued(&mut self, id: u16) {
        self.ids.entry(id).or_default().queued += 1;
    }

    pub(crate) fn refused(&mut self, node: usize, id: u16) {
        self.ids.entry(id).or_default().refused += 1;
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
        self.ids.entry(id).or_default().error_frames += 1;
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
        let s = self.ids.entry(id).or_default();
        s.sent += 1;
        if !babble {
            s.latencies_ns.push(latency_ns);
        }
        s.deadline_misses += u64::from(missed);
    }

    /// Marks `[start, end)` busy.
    pub(crate) fn busy(&mut self, start: u64, end: u64) {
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
        self.ids.values().map(|s| s.deadline_misses).sum()
    }
}
