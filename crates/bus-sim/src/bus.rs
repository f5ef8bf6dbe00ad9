//! The bus: transmit queues, arbitration, transmission, error confinement,
//! delivery. Time is an input: [`Bus::send`] and [`Bus::poll`] take the
//! current instant, and nothing reads a clock.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

use mdlg_wire::FdFrame;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

use crate::config::{BusConfig, NodeConfig, Phy};
use crate::metrics::Metrics;

/// A node's handle (its index in the order of [`Bus::add_node`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct NodeId(pub usize);

/// ISO 11898-1 fault confinement state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorState {
    /// Counters ≤ 127: sends active error flags.
    Active,
    /// A counter > 127: passive error flags, 8-bit suspend after sending.
    Passive,
    /// Transmit counter > 255: off the bus until recovery.
    BusOff,
}

/// Why [`Bus::send`] refused a frame. The frame is handed back.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SendError {
    /// The node's transmit queue is full.
    #[error("transmit queue full")]
    QueueFull(FdFrame),
    /// The payload does not fit the physical layer (over 8 bytes on
    /// classical CAN).
    #[error("payload too long for the physical layer")]
    TooLong(FdFrame),
    /// `now` is before an instant the bus has already simulated.
    #[error("time went backwards: {now_ns} ns < {bus_ns} ns")]
    TimeWentBack {
        /// Given instant \[ns\].
        now_ns: u64,
        /// Bus time \[ns\].
        bus_ns: u64,
    },
    /// No such node.
    #[error("no node {0}")]
    NoNode(usize),
}

/// A frame delivered to a node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Delivery {
    /// Instant the receiving software has it \[ns\].
    pub at_ns: u64,
    /// Sender.
    pub from: NodeId,
    /// The frame.
    pub frame: FdFrame,
    /// When the sender called [`Bus::send`] \[ns\].
    pub sent_ns: u64,
}

/// One frame attempt on the bus, kept when [`BusConfig::record`] is set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Record {
    /// Start of frame \[ns\].
    pub start_ns: u64,
    /// End of the frame or of the error frame \[ns\].
    pub end_ns: u64,
    /// Sender.
    pub from: NodeId,
    /// The frame.
    pub frame: FdFrame,
    /// Whether it was received (false: destroyed by an error frame).
    pub ok: bool,
}

#[derive(Debug, Clone, Copy)]
struct Pending {
    frame: FdFrame,
    /// The frame's bits on the wire and its time on the bus \[ns\]
    /// ([`Durations::frame`]), counted when it is queued: the count walks
    /// the payload a byte at a time, each step waiting on the last, and
    /// there nothing waits on it yet (in the arbitration everything
    /// after does); a retransmission reuses it.
    wire: (u32, u64),
    sent_ns: u64,
    ready_ns: u64,
    deadline_ns: Option<u64>,
    seq: u64,
}

/// A node's deliveries in order of their instants (then of their frames:
/// each carries its sequence number beside it): a deque kept sorted by
/// insertion from the back, where almost every delivery goes (they come in
/// bus order; only a delay spike lands one earlier), so a push and a pop
/// are O(1) as a rule.
#[derive(Debug, Default)]
struct RxQueue(VecDeque<(u64, Delivery)>);

/// A queued delivery's order: its instant, then its sequence number.
fn rx_key(&(seq, ref d): &(u64, Delivery)) -> (u64, u64) {
    (d.at_ns, seq)
}

impl RxQueue {
    fn len(&self) -> usize {
        self.0.len()
    }

    fn push(&mut self, seq: u64, d: Delivery) {
        let key = (d.at_ns, seq);
        if self.0.back().is_none_or(|e| rx_key(e) < key) {
            self.0.push_back((seq, d));
            return;
        }
        let mut i = self.0.len();
        while i > 0 && rx_key(&self.0[i - 1]) > key {
            i -= 1;
        }
        self.0.insert(i, (seq, d));
    }

    /// The first delivery's instant.
    fn first_at(&self) -> Option<u64> {
        self.0.front().map(|(_, d)| d.at_ns)
    }

    fn pop(&mut self) -> Option<Delivery> {
        self.0.pop_front().map(|(_, d)| d)
    }
}

/// A min-priority queue of `T` by a unique 96-bit key whose items stay put
/// in a slab: the heap moves only the key and the slot, packed in one
/// `u128` (a frame is about 70 bytes, and sifting them dominated the
/// emulator's cost; a `((u16, u64), u32)` tuple there was read back
/// across its padding, wider than it was written, which defeats the
/// store-to-load forwarding of every sift).
#[derive(Debug)]
struct SlabHeap<T> {
    heap: BinaryHeap<Reverse<u128>>,
    slab: Vec<T>,
    free: Vec<u32>,
}

impl<T: Copy> SlabHeap<T> {
    fn new() -> Self {
        Self {
            heap: BinaryHeap::new(),
            slab: Vec::new(),
            free: Vec::new(),
        }
    }

    fn len(&self) -> usize {
        self.heap.len()
    }

    fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }

    /// `key` below 2⁹⁶.
    fn push(&mut self, key: u128, item: T) {
        debug_assert!(key >> 96 == 0);
        let slot = match self.free.pop() {
            Some(s) => {
                self.slab[s as usize] = item;
                s
            }
            None => {
                self.slab.push(item);
                (self.slab.len() - 1) as u32
            }
        };
        self.heap.push(Reverse(key << 32 | u128::from(slot)));
    }

    fn peek(&self) -> Option<(u128, &T)> {
        self.heap
            .peek()
            .map(|&Reverse(e)| (e >> 32, &self.slab[e as u32 as usize]))
    }

    fn pop(&mut self) -> Option<(u128, T)> {
        let Reverse(e) = self.heap.pop()?;
        let s = e as u32;
        self.free.push(s);
        Some((e >> 32, self.slab[s as usize]))
    }
}

/// A ready queue's key: lowest identifier first, then first sent.
fn ready_key(id: u16, seq: u64) -> u128 {
    u128::from(id) << 64 | u128::from(seq)
}

/// The identifier of a [`ready_key`].
fn key_id(key: u128) -> u16 {
    (key >> 64) as u16
}

#[derive(Debug)]
pub(crate) struct Node {
    pub(crate) cfg: NodeConfig,
    /// Frames sent and not yet in `ready` (FIFO in time): they move there
    /// at an arbitration the node takes part in, once through the
    /// controller delay ([`Bus::stage_and_arbitrate`]).
    staging: VecDeque<Pending>,
    /// Frames ready for arbitration, by priority: lowest identifier, then
    /// first sent.
    ready: SlabHeap<Pending>,
    rx: RxQueue,
    pub(crate) tec: u16,
    pub(crate) rec: u16,
    pub(crate) state: ErrorState,
    /// Bus-off: rejoins at this instant (None: needs [`Bus::recover`]).
    off_until: Option<u64>,
    /// Error-passive suspend: may not start before this instant.
    suspend_until: u64,
    next_bus_off: usize,
}

impl Node {
    fn queued(&self) -> usize {
        self.staging.len() + self.ready.len()
    }

    fn offline_at(&self, t: u64) -> Option<u64> {
        self.cfg
            .faults
            .offline
            .iter()
            .find(|&&(a, b)| a <= t && t < b)
            .map(|&(_, b)| b)
    }

    fn babble_at(&self, t: u64) -> Option<(u64, u16, usize)> {
        let b = self.cfg.faults.babble?;
        (t < b.until_ns).then_some((b.from_ns.max(t), b.id, b.len))
    }

    /// Earliest instant ≥ `t` at which this node could start a frame, and
    /// whether it has anything to send then.
    fn earliest_start(&self, t: u64) -> Option<u64> {
        let mut e = match (self.ready.is_empty(), self.staging.front()) {
            (false, _) => t,
            (true, Some(p)) => p.ready_ns.max(t),
            (true, None) => u64::MAX,
        };
        if let Some((from, _, _)) = self.babble_at(t) {
            e = e.min(from);
        }
        if e == u64::MAX {
            return None;
        }
        e = e.max(self.suspend_until);
        if self.state == ErrorState::BusOff {
            e = e.max(self.off_until?);
        }
        // Offline windows are sorted by the caller's order; walk them.
        while let Some(until) = self.offline_at(e) {
            e = until;
        }
        Some(e)
    }
}

/// The emulated bus. See the crate docs for the model.
#[derive(Debug)]
pub struct Bus {
    cfg: BusConfig,
    pub(crate) nodes: Vec<Node>,
    rng: Pcg64Mcg,
    now_ns: u64,
    free_ns: u64,
    seq: u64,
    pub(crate) metrics: Metrics,
    records: Vec<Record>,
    /// Scratch list of a frame's receivers, reused across frames.
    scratch: Vec<usize>,
    /// The physical layer's fixed durations, computed once.
    dur: Durations,
    /// The next forced bus-off (instant, node), kept up to date as nodes
    /// are added and bus-offs happen (a scan of the nodes per frame
    /// otherwise).
    next_sched: Option<(u64, usize)>,
}

/// The durations the bus adds per frame, computed once from the physical
/// layer (each is otherwise a 64-bit division per frame).
#[derive(Debug, Clone, Copy)]
struct Durations {
    /// End of frame to its last bit: 3 nominal bits \[ns\].
    eof: u64,
    /// One nominal bit, rounded up \[ns\].
    bit: u64,
    /// ACK slot to the end of intermission \[ns\].
    tail: u64,
    /// Error flags, delimiter, intermission \[ns\].
    error_frame: u64,
    /// Error-passive suspend \[ns\].
    suspend: u64,
    /// Bus-off recovery \[ns\].
    recovery: u64,
    /// Nanoseconds per nominal and per data-phase bit of a CAN FD layer
    /// whose bit times are whole nanoseconds (every usual rate): a frame's
    /// time is then `nominal · a + data · b`, the same as
    /// [`Phy::frame_bits_ns`]'s rounded-up quotient, which divides exactly.
    fd_bit_ns: Option<(u64, u64)>,
}

impl Durations {
    fn new(phy: Phy) -> Self {
        let whole = |bps: u32| {
            (1_000_000_000 % u64::from(bps) == 0).then(|| 1_000_000_000 / u64::from(bps))
        };
        let fd_bit_ns = match phy {
            Phy::Fd {
                nominal_bps,
                data_bps,
            } => whole(nominal_bps).zip(whole(data_bps)),
            Phy::Classic { .. } => None,
        };
        Self {
            eof: phy.nominal_ns(3),
            bit: phy.nominal_ns(1),
            tail: phy.nominal_ns(TAIL_BITS),
            error_frame: phy.nominal_ns(ERROR_FRAME_BITS),
            suspend: phy.nominal_ns(SUSPEND_BITS),
            recovery: phy.nominal_ns(RECOVERY_BITS),
            fd_bit_ns,
        }
    }

    /// A frame's bits on the wire and its time on the bus \[ns\].
    fn frame(&self, phy: Phy, f: &FdFrame) -> Option<(u32, u64)> {
        match self.fd_bit_ns {
            Some((a, b)) => {
                let bits = mdlg_wire::timing::exact_bits(f);
                let ns = u64::from(bits.nominal) * a + u64::from(bits.data) * b;
                Some((bits.total(), ns))
            }
            None => phy.frame_bits_ns(f),
        }
    }
}

/// Error frame after the bit that failed: 6-bit flag, up to 6 bits of
/// superposed flags from the other nodes, 8-bit delimiter, 3-bit
/// intermission, all at the nominal rate.
const ERROR_FRAME_BITS: u64 = 6 + 6 + 8 + 3;
/// Bus-off recovery: 128 occurrences of 11 recessive bits.
const RECOVERY_BITS: u64 = 128 * 11;
/// Error-passive transmitter's suspend-transmission field.
const SUSPEND_BITS: u64 = 8;
/// ACK slot, ACK delimiter, EOF, intermission: after the CRC delimiter.
const TAIL_BITS: u64 = 2 + 7 + 3;

impl Bus {
    /// An empty bus.
    pub fn new(cfg: BusConfig) -> Self {
        Self {
            rng: Pcg64Mcg::seed_from_u64(cfg.seed),
            metrics: Metrics::new(cfg.load_bucket_ns),
            dur: Durations::new(cfg.phy),
            cfg,
            nodes: Vec::new(),
            now_ns: 0,
            free_ns: 0,
            seq: 0,
            records: Vec::new(),
            scratch: Vec::new(),
            next_sched: None,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &BusConfig {
        &self.cfg
    }

    /// Adds a node and returns its handle.
    pub fn add_node(&mut self, mut cfg: NodeConfig) -> NodeId {
        cfg.faults.offline.sort_unstable();
        cfg.faults.bus_off_at.sort_unstable();
        self.nodes.push(Node {
            cfg,
            staging: VecDeque::new(),
            ready: SlabHeap::new(),
            rx: RxQueue::default(),
            tec: 0,
            rec: 0,
            state: ErrorState::Active,
            off_until: None,
            suspend_until: 0,
            next_bus_off: 0,
        });
        self.metrics.add_node();
        self.next_sched = self.scan_scheduled();
        NodeId(self.nodes.len() - 1)
    }

    /// Number of nodes.
    pub fn node_count(&self) -> usize {
        self.nodes.len()
    }

    /// A node's configuration.
    pub fn node_config(&self, n: NodeId) -> Option<&NodeConfig> {
        self.nodes.get(n.0).map(|x| &x.cfg)
    }

    /// The instant simulated so far \[ns\].
    pub fn now_ns(&self) -> u64 {
        self.now_ns
    }

    /// A node's fault-confinement state and its transmit / receive error
    /// counters.
    pub fn error_state(&self, n: NodeId) -> Option<(ErrorState, u16, u16)> {
        self.nodes.get(n.0).map(|x| (x.state, x.tec, x.rec))
    }

    /// Frames waiting in a node's transmit queue.
    pub fn queued(&self, n: NodeId) -> usize {
        self.nodes.get(n.0).map_or(0, Node::queued)
    }

    /// Metrics so far.
    pub fn metrics(&self) -> &Metrics {
        &self.metrics
    }

    /// Every frame attempt, if [`BusConfig::record`] is set.
    pub fn records(&self) -> &[Record] {
        &self.records
    }

    /// Queues `frame` at node `from` at instant `now_ns`. `deadline_ns`:
    /// the instant by which it must be on the bus (counted in metrics).
    pub fn send(
        &mut self,
        from: NodeId,
        frame: FdFrame,
        now_ns: u64,
        deadline_ns: Option<u64>,
    ) -> Result<(), SendError> {
        if now_ns < self.now_ns {
            return Err(SendError::TimeWentBack {
                now_ns,
                bus_ns: self.now_ns,
            });
        }
        let Some(node) = self.nodes.get_mut(from.0) else {
            return Err(SendError::NoNode(from.0));
        };
        if frame.data().len() > self.cfg.phy.max_payload() {
            return Err(SendError::TooLong(frame));
        }
        if node.queued() >= node.cfg.tx_depth {
            self.metrics.refused(from.0, frame.id());
            return Err(SendError::QueueFull(frame));
        }
        let wire = self
            .dur
            .frame(self.cfg.phy, &frame)
            .expect("payload checked above");
        self.seq += 1;
        node.staging.push_back(Pending {
            frame,
            wire,
            sent_ns: now_ns,
            ready_ns: now_ns + node.cfg.tx_delay_ns,
            deadline_ns,
            seq: self.seq,
        });
        self.metrics.queued(frame.id());
        Ok(())
    }

    /// Takes the next frame delivered to `node` at or before `now_ns`.
    pub fn recv(&mut self, node: NodeId, now_ns: u64) -> Option<Delivery> {
        let n = self.nodes.get_mut(node.0)?;
        match n.rx.first_at() {
            Some(at) if at <= now_ns => n.rx.pop(),
            _ => None,
        }
    }

    /// Brings a bus-off node back (a controller reset by its software).
    pub fn recover(&mut self, node: NodeId) {
        if let Some(n) = self.nodes.get_mut(node.0) {
            if n.state == ErrorState::BusOff {
                n.state = ErrorState::Active;
                n.tec = 0;
                n.rec = 0;
                n.off_until = None;
            }
        }
    }

    /// The next instant at which something happens on the bus or a frame
    /// becomes deliverable, if any: an event loop sleeps until then.
    pub fn next_event_ns(&self) -> Option<u64> {
        let start = self.next_start().map(|(t, _)| t);
        let rx = self.nodes.iter().filter_map(|n| n.rx.first_at()).min();
        let sched = self.next_sched.map(|(t, _)| t);
        [start, rx, sched].into_iter().flatten().min()
    }

    /// The first instant at which a node can start a frame, and which can.
    fn next_start(&self) -> Option<(u64, Starters)> {
        let base = self.free_ns.max(self.now_ns);
        let (mut first, mut mask, mut any) = (u64::MAX, 0u64, false);
        for (i, n) in self.nodes.iter().enumerate() {
            if let Some(e) = n.earliest_start(base) {
                // Node i's bit (only read where there are at most 64).
                let bit = 1u64.wrapping_shl(i as u32);
                if !any || e < first {
                    (first, mask, any) = (e, bit, true);
                } else if e == first {
                    mask |= bit;
                }
            }
        }
        let who = if self.nodes.len() <= 64 {
            Starters::Only(mask)
        } else {
            Starters::Ask
        };
        any.then_some((first, who))
    }

    fn scan_scheduled(&self) -> Option<(u64, usize)> {
        self.nodes
            .iter()
            .enumerate()
            .filter_map(|(i, n)| n.cfg.faults.bus_off_at.get(n.next_bus_off).map(|&t| (t, i)))
            .min()
    }

    /// Runs every bus event up to and including `now_ns`. A frame that
    /// starts by `now_ns` is transmitted whole (its deliveries carry their
    /// own instants; [`Bus::recv`] hands them out when due). Frames sent at
    /// `now_ns` after this call cannot join an arbitration that started at
    /// `now_ns`.
    pub fn poll(&mut self, now_ns: u64) {
        loop {
            let next = self.next_start();
            let start = next.map(|(t, _)| t);
            match (next, self.next_sched) {
                (_, Some((ts, i))) if ts <= now_ns && start.is_none_or(|s| ts <= s) => {
                    self.nodes[i].next_bus_off += 1;
                    self.next_sched = self.scan_scheduled();
                    self.enter_bus_off(i, ts);
                }
                (Some((t, who)), _) if t <= now_ns => self.transmit_at(t, who),
                _ => break,
            }
        }
        self.now_ns = self.now_ns.max(now_ns);
    }

    fn enter_bus_off(&mut self, i: usize, t: u64) {
        let recovery = self.dur.recovery;
        let n = &mut self.nodes[i];
        n.state = ErrorState::BusOff;
        n.tec = 256;
        n.off_until = self.cfg.auto_recover.then_some(t + recovery);
        self.metrics.bus_off(i);
    }

    /// Error state from the counters; bus-off is sticky until recovery.
    fn update_state(&mut self, i: usize, t: u64) {
        let n = &mut self.nodes[i];
        if n.state == ErrorState::BusOff {
            return;
        }
        if n.tec > 255 {
            self.enter_bus_off(i, t);
        } else if n.tec > 127 || n.rec > 127 {
            n.state = ErrorState::Passive;
        } else {
            n.state = ErrorState::Active;
        }
    }

    /// One bus event at `t`: arbitration among the nodes that can start,
    /// then the winner's frame, either destroyed by an error frame or
    /// delivered. The random draws happen in a fixed order (error, its
    /// detector, its place in the frame; then per receiver loss and spike),
    /// so a seed gives one run.
    fn transmit_at(&mut self, t: u64, who: Starters) {
        let Some((s, is_babble)) = self.stage_and_arbitrate(t, who) else {
            // Nothing could start after all (a window opened and closed).
            self.free_ns = t + 1;
            return;
        };
        let pending = self.offered(s, is_babble, t);
        let (bits, dur) = pending.wire;
        // Receivers: connected nodes other than the sender; with them, the
        // chance that no participant's transceiver sees a bit wrong
        // (receivers in order, then the sender) and the sum of their rates.
        let bits = f64::from(bits);
        let mut receivers = core::mem::take(&mut self.scratch);
        receivers.clear();
        let (mut p_ok, mut weights) = (1.0, 0.0);
        let mut odds = |ber: f64| {
            if ber > 0.0 {
                p_ok *= (1.0 - ber).powf(bits);
                weights += ber;
            }
        };
        for (i, n) in self.nodes.iter().enumerate() {
            if i != s && n.state != ErrorState::BusOff && n.offline_at(t).is_none() {
                receivers.push(i);
                odds(n.cfg.faults.bit_error_rate);
            }
        }
        odds(self.nodes[s].cfg.faults.bit_error_rate);
        let error = self.draw_error(s, &receivers, (p_ok, weights), dur);
        let ack_error = receivers.is_empty();
        let destroyed = match error {
            Some(e) => e.detector == s || self.nodes[e.detector].state == ErrorState::Active,
            None => false,
        };
        let tx = Transmission {
            t,
            sender: s,
            dur,
            pending,
            babble: is_babble,
        };
        if ack_error || destroyed {
            self.error_frame(&tx, &receivers, error, ack_error);
        } else {
            // Success (possibly with one error-passive receiver that missed it).
            self.deliver(&tx, &receivers, error.map(|e| e.detector));
        }
        self.scratch = receivers;
    }

    /// Arbitration at `t`, each node first brought up to `t` (its bus-off
    /// recovery completes at the first arbitration after it; frames whose
    /// transmit delay has passed join its ready queue): every node able to
    /// start at `t` offers its highest-priority frame (or its babbling
    /// idiot's); the lowest identifier wins bit by bit. Two nodes sending
    /// one identifier is a configuration error on a real bus; here the
    /// lower node index wins. The winner and whether it babbles.
    ///
    /// `who`: the nodes whose earliest start [`Bus::next_start`] found to be
    /// `t` (the first of all). A node's earliest start from an instant
    /// `b ≤ t` is `t` exactly when its earliest start from `t` is (the
    /// instant is monotone in `b`, and a start is one from itself), so
    /// only these are asked for frames; the others' staged frames join
    /// their ready queues at an arbitration they take part in (the queue's
    /// order is by identifier and sequence, not by when they joined).
    fn stage_and_arbitrate(&mut self, t: u64, who: Starters) -> Option<(usize, bool)> {
        let mut winner: Option<(u16, usize, bool)> = None;
        for (i, n) in self.nodes.iter_mut().enumerate() {
            if n.state == ErrorState::BusOff && n.off_until.is_some_and(|u| u <= t) {
                n.state = ErrorState::Active;
                n.tec = 0;
                n.rec = 0;
                n.off_until = None;
            }
            match who {
                Starters::Only(mask) if mask >> i & 1 == 0 => continue,
                Starters::Ask if n.earliest_start(t) != Some(t) => continue,
                _ => {}
            }
            while n.staging.front().is_some_and(|p| p.ready_ns <= t) {
                let p = n.staging.pop_front().expect("front checked");
                n.ready.push(ready_key(p.frame.id(), p.seq), p);
            }
            let queued = n.ready.peek().map(|(k, _)| key_id(k));
            let babble = n
                .babble_at(t)
                .filter(|&(from, _, _)| from <= t)
                .map(|(_, id, _)| id);
            let (id, is_babble) = match (queued, babble) {
                (Some(q), Some(b)) if b < q => (b, true),
                (Some(q), _) => (q, false),
                (None, Some(b)) => (b, true),
                (None, None) => continue,
            };
            if winner.is_none_or(|(wid, _, _)| id < wid) {
                winner = Some((id, i, is_babble));
            }
        }
        winner.map(|(_, i, b)| (i, b))
    }

    /// The frame node `s` puts on the bus at `t`: its queue's head, or a
    /// babbling idiot's frame.
    fn offered(&self, s: usize, is_babble: bool, t: u64) -> Pending {
        if is_babble {
            let (_, id, len) = self.nodes[s].babble_at(t).expect("babble checked");
            let len =
                mdlg_wire::frame::round_up_len(len.min(self.cfg.phy.max_payload())).unwrap_or(8);
            let frame = FdFrame::new(id, &[0xA5; 64][..len]).expect("valid babble frame");
            Pending {
                wire: self
                    .dur
                    .frame(self.cfg.phy, &frame)
                    .expect("babble fits the layer"),
                frame,
                sent_ns: t,
                ready_ns: t,
                deadline_ns: None,
                seq: 0,
            }
        } else {
            *self.nodes[s].ready.peek().expect("winner has a frame").1
        }
    }

    /// Bit errors: each participant's transceiver sees each of the frame's
    /// bits wrong with its own rate (`p_ok`: the chance that none does;
    /// `weights`: the sum of the rates); the first detector is drawn in
    /// proportion, and where in the frame (`dur` long) it sees the error,
    /// uniformly.
    fn draw_error(
        &mut self,
        s: usize,
        receivers: &[usize],
        (p_ok, weights): (f64, f64),
        dur: u64,
    ) -> Option<BitErrorDraw> {
        if !(weights > 0.0 && self.rng.random::<f64>() >= p_ok) {
            return None;
        }
        let mut pick = self.rng.random::<f64>() * weights;
        let mut det = s;
        for &i in receivers.iter().chain(core::iter::once(&s)) {
            let ber = self.nodes[i].cfg.faults.bit_error_rate;
            if ber > 0.0 {
                det = i;
                if pick < ber {
                    break;
                }
                pick -= ber;
            }
        }
        let at = (self.rng.random::<f64>() * dur as f64) as u64;
        Some(BitErrorDraw {
            detector: det,
            at_ns: at,
        })
    }

    /// An error frame: the sender keeps the frame and retries; the error
    /// counters move as ISO 11898-1 says.
    fn error_frame(
        &mut self,
        tx: &Transmission,
        receivers: &[usize],
        error: Option<BitErrorDraw>,
        ack_error: bool,
    ) {
        let (t, s, dur, frame) = (tx.t, tx.sender, tx.dur, tx.pending.frame);
        let d = self.dur;
        let upto = if ack_error {
            dur - d.tail + d.bit
        } else {
            error.map_or(dur, |e| e.at_ns)
        };
        let end = t + upto + d.error_frame;
        self.metrics.busy(t, end);
        self.metrics.error_frame(s, frame.id());
        let passive_ack = ack_error && self.nodes[s].state == ErrorState::Passive;
        if !passive_ack {
            // ISO 11898-1: an error-passive sender seeing only an ACK
            // error does not count it (the lone-node rule).
            self.nodes[s].tec += 8;
        }
        if let Some(e) = error {
            for &r in receivers {
                let inc = if r == e.detector { 1 + 8 } else { 1 };
                self.nodes[r].rec = self.nodes[r].rec.saturating_add(inc).min(255);
            }
        }
        for &r in receivers {
            self.update_state(r, end);
        }
        self.update_state(s, end);
        if self.nodes[s].state == ErrorState::Passive {
            self.nodes[s].suspend_until = end + d.suspend;
        }
        self.record(tx, end, false);
        self.free_ns = end;
    }

    /// A frame that went through: the sender's queue and counters, then
    /// each receiver's delivery (unless it is the one error-passive
    /// receiver that `missed` it, filters it out, loses it, or overruns).
    fn deliver(&mut self, tx: &Transmission, receivers: &[usize], missed: Option<usize>) {
        let (t, s, id) = (tx.t, tx.sender, tx.pending.frame.id());
        let end = t + tx.dur;
        let eof = end - self.dur.eof;
        if !tx.babble {
            self.nodes[s].ready.pop();
        }
        let n = &mut self.nodes[s];
        n.tec = n.tec.saturating_sub(1);
        if n.state == ErrorState::Passive {
            n.suspend_until = end + self.dur.suspend;
        }
        self.update_state(s, end);
        for &r in receivers {
            let node = &mut self.nodes[r];
            if Some(r) == missed {
                node.rec = node.rec.saturating_add(1);
                self.metrics.rx_lost(r);
                self.update_state(r, end);
                continue;
            }
            node.rec = match node.rec {
                0 => 0,
                1..=127 => node.rec - 1,
                _ => 119,
            };
            // A receive counter only falls here: the node stays as it is
            // or becomes active (bus-off is sticky; only `tec` can make it
            // passive).
            if node.state == ErrorState::Passive && node.tec <= 127 && node.rec <= 127 {
                node.state = ErrorState::Active;
            }
            if !node.cfg.accepts(id) {
                continue;
            }
            let loss = node.cfg.faults.rx_loss;
            if loss > 0.0 && self.rng.random::<f64>() < loss {
                self.metrics.rx_lost(r);
                continue;
            }
            let mut at = eof + node.cfg.rx_delay_ns;
            if let Some(sp) = node.cfg.faults.spike {
                if self.rng.random::<f64>() < sp.probability {
                    at += sp.extra_ns;
                }
            }
            if node.rx.len() >= node.cfg.rx_depth {
                self.metrics.rx_overrun(r);
                continue;
            }
            self.seq += 1;
            node.rx.push(
                self.seq,
                Delivery {
                    at_ns: at,
                    from: NodeId(s),
                    frame: tx.pending.frame,
                    sent_ns: tx.pending.sent_ns,
                },
            );
        }
        self.metrics.busy(t, end);
        self.metrics.delivered(
            s,
            id,
            eof - tx.pending.sent_ns,
            tx.pending.deadline_ns.is_some_and(|d| eof > d),
            tx.babble,
        );
        self.record(tx, end, true);
        self.free_ns = end;
    }

    /// Appends the transmission to the record, if recording.
    fn record(&mut self, tx: &Transmission, end_ns: u64, ok: bool) {
        if self.cfg.record {
            self.records.push(Record {
                start_ns: tx.t,
                end_ns,
                from: NodeId(tx.sender),
                frame: tx.pending.frame,
                ok,
            });
        }
    }

    /// The physical layer.
    pub fn phy(&self) -> Phy {
        self.cfg.phy
    }
}

/// The nodes able to start at an arbitration's instant ([`Bus::next_start`]).
#[derive(Debug, Clone, Copy)]
enum Starters {
    /// Bit `i` for node `i` (a bus of at most 64 nodes).
    Only(u64),
    /// Each node asked again (more than 64 nodes).
    Ask,
}

/// One frame on the bus: its start, sender, duration and the frame as
/// queued (or babbled).
struct Transmission {
    t: u64,
    sender: usize,
    dur: u64,
    pending: Pending,
    babble: bool,
}

/// A bit error drawn for one transmission: the node that detects it first
/// and when, from the frame's start \[ns\].
#[derive(Clone, Copy)]
struct BitErrorDraw {
    detector: usize,
    at_ns: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_times_from_whole_bit_times_equal_the_physical_layers() {
        let phys = [
            Phy::FD_1_5,
            Phy::FD_1_2,
            Phy::FD_1_8,
            // 1e9 / 3e6 is not whole: the quotient itself.
            Phy::Fd {
                nominal_bps: 500_000,
                data_bps: 3_000_000,
            },
            Phy::CLASSIC_1M,
        ];
        let mut x = 0x2545_F491_4F6C_DD1Du64;
        for phy in phys {
            let d = Durations::new(phy);
            let lens: Vec<usize> = mdlg_wire::frame::DLC_LEN
                .iter()
                .map(|&l| usize::from(l))
                .filter(|&l| l <= phy.max_payload())
                .collect();
            for k in 0..2_000usize {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                let len = lens[k % lens.len()];
                let data: Vec<u8> = (0..len).map(|i| (x >> (i % 57)) as u8).collect();
                let f = FdFrame::new((x >> 20) as u16 & 0x7FF, &data).unwrap();
                assert_eq!(d.frame(phy, &f), phy.frame_bits_ns(&f), "{phy:?} {f:?}");
            }
            assert_eq!(d.eof, phy.nominal_ns(3));
            assert_eq!(d.recovery, phy.nominal_ns(RECOVERY_BITS));
        }
    }
}
