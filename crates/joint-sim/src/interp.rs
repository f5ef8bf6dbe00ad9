//! The segment interpreter: frames in; set-points, faults and status
//! frames out. Sans-IO and allocation-free: the caller passes every frame
//! with its local time of arrival and calls [`Interpreter::tick`] at the
//! servo rate with the local time \[ns\] and the drive's feedback.
//!
//! Life of a stream: a segment frame with a start record configures the
//! stream (the joint holds the start position); rows fill a queue of
//! capacity `N` (a const generic, so the interpreter can live in a
//! `static`); `Start` fixes the master instant of stream time 0; playback
//! evaluates the current segment at the synchronised master time, with
//! analytic velocity and acceleration for feed-forward, and moves to the
//! next segment exactly at its boundary (the segments share end states, so
//! the hand-off never jumps); `End` says no more rows follow, after which
//! the joint holds the final state.
//!
//! Predicates ξ, checked every tick: following error, velocity, torque,
//! position limits, and an underrun (the queued segments end sooner than a
//! stop would need, before `End`). When one fires, or on `Halt`, the joint
//! stops **along its path**: stream time itself is braked from rate 1 to 0
//! by a jerk-limited profile ([`Config::path_stop`], in stream seconds per
//! second), and the segments are evaluated at that braked time, so every
//! joint that brakes the same way stays on the planned path (the master's
//! `Halt` carries the instant the first joint began; joints that hear it
//! later join the same profile). Without segments ahead (nothing queued), or
//! on an emergency stop, the joint runs a jerk-limited stop ([`crate::stop`])
//! from its current reference state instead. Either way the reference never
//! jumps, and the fault goes to the master in a status frame at once. `Resume` clears a stopped joint,
//! which then waits for a new stream (a new start record in frame 0).
//!
//! Frames are cheap to take: a segment frame is checked whole when it
//! arrives (one pass over its bits, integers only: sequence, every row's
//! syntax and spans, room in the queue, the atoms it needs; coefficients
//! are checked and skipped, not decoded), accepted or refused with an
//! [`RxError`], and kept; its rows become segments (this joint's own only,
//! from its own and its predictors' coefficients) over the
//! [`Interpreter::tick`]s of servo periods that checked no frame, half a
//! row per tick (one tick parses a row, the next builds the segment; a
//! frame check in between takes the parse back), or at once when playback
//! needs the next segment before that. Accepted means accepted: the
//! status frame acknowledges it, and its rows decode without error.
//!
//! Secured mode ([`Interpreter::secure`], `mdlg_secure`, `docs/security.md`):
//! every frame must carry a valid trailer of the session the master's
//! announcement opened (a fresh counter for its identifier, a MAC under the
//! session key); anything else is refused with [`RxError::Auth`] before it is
//! parsed, counted, and reported in the status frame, which goes out sealed.
//!
//! Learned atoms: a setup transfer (`0x080`, content
//! [`SETUP_LEARNED_ATOMS`]) is reassembled, checked (CRC-32, then
//! [`LearnedAtoms::from_bytes`]) and kept across streams until another
//! replaces it; a stream whose start record names its tag plays atom blocks
//! with it. A segment frame with an atom block the joint cannot expand (no
//! alphabet yet, another tag) is refused whole, so the master's resend
//! delivers it once the transfer is in. A transfer that would replace the
//! alphabet a loaded stream plays with is refused ([`RxError::Busy`]).

use heapless::Deque;
use mdlg_core::math::abs;
use mdlg_core::poly::{Segment, State};
use mdlg_core::poly32::Prepared;
use mdlg_core::stream::{
    usable_atoms, JointDecoder, LearnedAtoms, Row, StreamError, SETUP_LEARNED_ATOMS,
};
use mdlg_secure::{AuthError, AuthStats, Key, Opened, Secure, TRAILER};
use mdlg_wire::msg::{
    decode_with, encode_with, Command, DecodeError, Fault, FrameRows, Message, RowCursor,
    SegmentReader, Status,
};
use mdlg_wire::setup::{Progress, SetupError, SetupReader};
use mdlg_wire::FdFrame;

use crate::clock::SyncClock;
use crate::stop::{Stop, StopLimits};

/// Limits the predicates check. Defaults are generous placeholders; set them
/// per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Largest |reference − measured position| \[rad\]. Default 0.05.
    pub following_error: f64,
    /// Largest |measured velocity| [rad/s]. Default 5.
    pub velocity: f64,
    /// Largest |measured torque| [N·m]. Default: unlimited.
    pub torque: f64,
    /// Position range \[rad\]. Default: unlimited.
    pub position: (f64, f64),
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            following_error: 0.05,
            velocity: 5.0,
            torque: f64::INFINITY,
            position: (f64::NEG_INFINITY, f64::INFINITY),
        }
    }
}

/// Interpreter settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    /// This joint's index in the stream (0-based). Default 0.
    pub joint: u8,
    /// Predicate limits.
    pub limits: Limits,
    /// Controlled stop (fault, halt, underrun). Default A = 5 rad/s²,
    /// J = 100 rad/s³.
    pub stop: StopLimits,
    /// Emergency stop. Default A = 20 rad/s², J = 1000 rad/s³.
    pub estop: StopLimits,
    /// Path stop: braking of stream time [1/s², 1/s³]. Default A = 5,
    /// J = 100: 0.25 s and 0.13 s of stream time from full speed.
    pub path_stop: StopLimits,
    /// Status frame period [µs of local time]; 0 disables. Default 10 ms.
    pub status_period_us: u32,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            joint: 0,
            limits: Limits::default(),
            stop: StopLimits {
                accel: 5.0,
                jerk: 100.0,
            },
            estop: StopLimits {
                accel: 20.0,
                jerk: 1000.0,
            },
            path_stop: StopLimits {
                accel: 5.0,
                jerk: 100.0,
            },
            status_period_us: 10_000,
        }
    }
}

/// Drive feedback for one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Feedback {
    /// Measured joint position \[rad\].
    pub position: f64,
    /// Measured joint velocity [rad/s].
    pub velocity: f64,
    /// Measured joint torque [N·m].
    pub torque: f64,
}

/// What the interpreter is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// No stream: holds the last reference.
    Idle,
    /// A stream is configured; holding its start state until `Start`.
    Ready,
    /// Playing the stream.
    Playing,
    /// The stream ended (`End` received and played out): holding.
    Finished,
    /// A controlled stop in progress.
    Stopping,
    /// Stopped after a fault or halt, holding; `Resume` clears.
    Stopped,
}

/// Why a frame was refused. Nothing accepted before is lost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum RxError {
    /// The frame does not decode (or its rows do not parse).
    #[error("frame: {0}")]
    Decode(#[from] DecodeError),
    /// The segment queue cannot take the frame's segments for this joint;
    /// send it again later.
    #[error("segment queue full ({free} free, {rows} segments for this joint)")]
    QueueFull {
        /// Free places.
        free: usize,
        /// This joint's segments in the frame.
        rows: usize,
    },
    /// The stream has fewer joints than this joint's index.
    #[error("stream has {joints} joints, this is joint {joint}")]
    NoSuchJoint {
        /// Joints in the stream.
        joints: u8,
        /// This joint.
        joint: u8,
    },
    /// A new stream (start record) while one is playing, or a setup
    /// transfer that would replace the learned atoms a loaded stream plays
    /// with (they do not change under it).
    #[error("start record while playing, or new atoms while a stream uses the held ones")]
    Busy,
    /// A setup transfer out of order, too long or failing its CRC (a CRC
    /// failure discards the transfer; the atoms held before stay).
    #[error("setup transfer: {0}")]
    Setup(SetupError),
    /// A complete learned-atoms transfer whose bytes do not parse; the
    /// atoms held before stay.
    #[error("learned atoms: {0}")]
    Atoms(StreamError),
    /// Secured mode: the frame failed authentication (forged, replayed,
    /// of another session, or unsecured) and was not parsed.
    #[error("authentication: {0}")]
    Auth(AuthError),
}

/// One tick's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    /// Reference: position \[rad\], velocity [rad/s], acceleration [rad/s²].
    pub reference: State,
    /// Mode after the tick.
    pub mode: Mode,
    /// Active fault.
    pub fault: Fault,
    /// A status frame to send, when one is due.
    pub status: Option<FdFrame>,
}

/// The segment being played: its single-precision form
/// ([`mdlg_core::poly32`]), prepared once when it becomes current, and the
/// stream time it ends at. A tick then costs one f64 subtraction and f32
/// arithmetic (a Cortex-M4F has no f64 hardware).
#[derive(Debug, Clone, Copy)]
struct Current {
    seg: Segment,
    prep: Prepared,
    /// `t0 + dur` \[s\].
    end: f64,
    ahead: Ahead,
}

/// Ticks a host evaluates side by side ([`Ahead`]): four f32 lanes fill
/// an SSE or NEON register. A drive MCU's scalar FPU would only do four
/// ticks' work in one, so there it is one, and every tick evaluates its
/// own τ (the same worst case as before).
const AHEAD: usize = if cfg!(any(target_arch = "x86_64", target_arch = "aarch64")) {
    4
} else {
    1
};

/// The states at the τ of this tick and the next `AHEAD − 1` at the same
/// period, evaluated together ([`Prepared::states`]: each lane bit for bit
/// the single evaluation). A later tick whose τ is one of them, bit for
/// bit, takes its state from here; any other τ (a clock correction, a
/// jittered tick, a braked stream time) is evaluated afresh. What a tick
/// returns is therefore a function of its τ alone, as without it.
#[derive(Debug, Clone, Copy)]
struct Ahead {
    /// `τ.to_bits()` per lane; a NaN pattern (never looked up) when empty.
    tau: [u32; AHEAD],
    state: [State; AHEAD],
}

impl Ahead {
    const EMPTY: Self = Self {
        tau: [u32::MAX; AHEAD],
        state: [State {
            p: 0.0,
            v: 0.0,
            a: 0.0,
        }; AHEAD],
    };
}

impl Current {
    fn new(seg: Segment) -> Self {
        Self {
            seg,
            prep: Prepared::new(&seg),
            end: seg.t0 + seg.dur,
            ahead: Ahead::EMPTY,
        }
    }

    /// τ at stream time `t` \[s\], clamped to the segment.
    #[inline]
    fn tau(&self, t: f64) -> f32 {
        mdlg_core::poly32::tau_clamped(t - self.seg.t0, self.prep.dur32())
    }

    /// The reference at stream time `t` \[s\], clamped to the segment.
    #[inline]
    fn state_at(&self, t: f64) -> State {
        // A NaN τ stays NaN and trips the finite check of `tick`.
        self.prep.state(self.tau(t))
    }

    /// [`Self::state_at`], from the look-ahead when it holds `t`'s τ;
    /// otherwise evaluated with the τ of the stream times `later(k)`,
    /// k = 1 … `AHEAD − 1` (the coming ticks'), kept for them.
    #[inline]
    fn state_ahead(&mut self, t: f64, later: impl Fn(usize) -> f64) -> State {
        let tau = self.tau(t);
        if AHEAD == 1 || tau.is_nan() {
            return self.prep.state(tau);
        }
        let key = tau.to_bits();
        if let Some(k) = self.ahead.tau.iter().position(|&b| b == key) {
            return self.ahead.state[k];
        }
        let mut taus = [tau; AHEAD];
        for (k, t) in taus.iter_mut().enumerate().skip(1) {
            *t = self.tau(later(k));
        }
        self.ahead = Ahead {
            tau: taus.map(f32::to_bits),
            state: self.prep.states(&taus),
        };
        self.ahead.state[0]
    }

    /// The end state, which the next segment inherits.
    fn end_state(&self) -> State {
        self.prep.state(1.0)
    }
}

/// Stream time \[s\] at local time `now_ns`, for a stream whose time 0 is
/// master instant `start_ns`.
#[inline]
fn stream_seconds(clock: &SyncClock, start_ns: f64, now_ns: u64) -> f64 {
    (clock.master_ns(now_ns) - start_ns) * 1e-9
}

/// Accepted segment frames whose rows are not decoded yet (beyond these,
/// the oldest is decoded at once to make room).
pub const PENDING_FRAMES: usize = 4;

/// Accepted frames with rows left to decode, oldest first: a ring whose
/// next free slot a frame is checked into, so taking a frame copies it
/// once (from the bus buffer).
#[derive(Debug, Clone)]
struct Pending {
    slots: [FrameRows; PENDING_FRAMES],
    head: usize,
    len: usize,
}

impl Pending {
    fn new() -> Self {
        Self {
            slots: core::array::from_fn(|_| FrameRows::default()),
            head: 0,
            len: 0,
        }
    }

    fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn is_full(&self) -> bool {
        self.len == PENDING_FRAMES
    }

    fn front_mut(&mut self) -> Option<&mut FrameRows> {
        (self.len > 0).then(|| &mut self.slots[self.head])
    }

    fn pop_front(&mut self) {
        if self.len > 0 {
            self.head = (self.head + 1) % PENDING_FRAMES;
            self.len -= 1;
        }
    }

    /// The slot that is [`Self::free_slot`] once the ring is cleared.
    fn first_slot(&mut self) -> &mut FrameRows {
        &mut self.slots[self.head]
    }

    /// The slot the next frame is checked into (the oldest's when full).
    fn free_slot(&mut self) -> &mut FrameRows {
        &mut self.slots[(self.head + self.len) % PENDING_FRAMES]
    }

    /// Keeps the frame in [`Self::free_slot`].
    fn push_free_slot(&mut self) {
        if self.len < PENDING_FRAMES {
            self.len += 1;
        }
    }

    fn clear(&mut self) {
        self.len = 0;
    }
}

/// The interpreter; `N` is the segment queue capacity.
#[derive(Debug, Clone)]
pub struct Interpreter<const N: usize> {
    cfg: Config,
    reader: SegmentReader,
    dec: JointDecoder,
    queue: Deque<Segment, N>,
    /// Accepted frames with rows left to decode, oldest first.
    pending: Pending,
    /// This joint's segments in `pending`.
    pending_own: usize,
    /// A segment frame was checked since the last tick: that tick decodes
    /// nothing ahead of need (one unit of receive work per servo period).
    checked_since_tick: bool,
    /// The row being decoded (reused: a row is about 1 kB).
    row: Row,
    /// `row` holds the oldest pending frame's next row, parsed by a tick
    /// and not built yet (the next tick builds it): the frame's cursor
    /// before it, to take it back if a frame check needs the scratch.
    parsed: Option<RowCursor>,
    current: Option<Current>,
    mode: Mode,
    fault: Fault,
    stop: Option<Stop>,
    /// Path stop: the braking profile of stream time and its start
    /// [master ns].
    time_stop: Option<(Stop, f64)>,
    /// The least stream time that must stay covered ahead of playback
    /// (`stop_distance` + 2 ms) before an underrun stop begins \[s\].
    stop_margin: f64,
    /// Stream time at which playback must begin an underrun stop: what the
    /// received rows cover (the earliest end among every joint's segments
    /// and this joint's own last one) less `stop_margin` \[s\].
    underrun_at: f64,
    clock: SyncClock,
    start_at_us: Option<u32>,
    /// `start_at_us` in ns as f64 (0 when unset), for `stream_time`.
    start_ns: f64,
    ended: bool,
    reference: State,
    have_reference: bool,
    last_status_ns: Option<u64>,
    last_tick_ns: Option<u64>,
    following_error: f64,
    last_position: f64,
    /// Reassembles setup transfers (the largest learned alphabet fits).
    setup: SetupReader<[u8; LearnedAtoms::MAX_BYTES]>,
    /// The learned atoms received last, kept across streams.
    atoms: Option<LearnedAtoms>,
    /// The secured mode, when a key is provisioned.
    secure: Option<Secure>,
}

impl<const N: usize> Interpreter<N> {
    /// A new interpreter.
    pub fn new(cfg: Config) -> Self {
        let stop_distance = {
            let s = Stop::new(
                State {
                    p: 0.0,
                    v: 1.0,
                    a: 0.0,
                },
                cfg.path_stop,
            );
            s.state_at(s.duration()).p
        };
        Self {
            cfg,
            reader: SegmentReader::new(),
            dec: JointDecoder::new(cfg.joint, 0.0),
            queue: Deque::new(),
            pending: Pending::new(),
            pending_own: 0,
            checked_since_tick: false,
            row: Row::default(),
            parsed: None,
            current: None,
            mode: Mode::Idle,
            fault: Fault::None,
            stop: None,
            time_stop: None,
            stop_margin: stop_distance + 0.002,
            underrun_at: f64::NEG_INFINITY,
            clock: SyncClock::new(),
            start_at_us: None,
            start_ns: 0.0,
            ended: false,
            reference: State::default(),
            have_reference: false,
            last_status_ns: None,
            last_tick_ns: None,
            following_error: 0.0,
            last_position: 0.0,
            setup: SetupReader::new([0; LearnedAtoms::MAX_BYTES]),
            atoms: None,
            secure: None,
        }
    }

    /// Turns the secured mode on (`mdlg_secure`): from now on every frame
    /// must carry a valid trailer of the session that the master's
    /// announcement opens, and status frames go out sealed. `session_floor`
    /// is the last session counter this joint accepted, kept in
    /// non-volatile memory (0 when provisioned): announcements at or below
    /// it are refused, so a recorded session cannot be replayed after a
    /// reboot. Store [`Self::session_floor`] whenever it changes.
    pub fn secure(&mut self, key: Key, session_floor: u32) {
        self.secure = Some(Secure::new(key, session_floor));
    }

    /// What the secured mode refused and accepted (`None` when off).
    pub fn auth_stats(&self) -> Option<AuthStats> {
        self.secure.as_ref().map(Secure::stats)
    }

    /// The last session counter accepted, to keep in non-volatile memory
    /// (`None` when the secured mode is off).
    pub fn session_floor(&self) -> Option<u32> {
        self.secure.as_ref().map(Secure::floor)
    }

    fn trailer(&self) -> usize {
        if self.secure.is_some() {
            TRAILER
        } else {
            0
        }
    }

    /// The learned atoms this joint holds (from the last complete setup
    /// transfer of content [`SETUP_LEARNED_ATOMS`]).
    pub fn atoms(&self) -> Option<&LearnedAtoms> {
        self.atoms.as_ref()
    }

    /// The mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The active fault.
    pub fn fault(&self) -> Fault {
        self.fault
    }

    /// Segments queued, not counting the one playing (decoded, and in
    /// accepted frames still to decode).
    pub fn queued(&self) -> usize {
        self.queue.len() + self.pending_own
    }

    /// The next segment frame sequence number this joint accepts (every
    /// frame before it has been accepted).
    pub fn next_seq(&self) -> u16 {
        self.reader.next_seq()
    }

    /// The clock.
    pub fn clock(&self) -> &SyncClock {
        &self.clock
    }

    /// The last reference.
    pub fn reference(&self) -> State {
        self.reference
    }

    /// Begins a stop along the path, braking stream time from master time
    /// `from_master_ns` (in the past: the profile is joined where it is by
    /// now). Falls back to a joint-space stop when not playing.
    fn begin_path_stop(&mut self, fault: Fault, from_master_ns: f64) {
        if self.mode != Mode::Playing || self.start_at_us.is_none() {
            let lim = self.cfg.stop;
            self.begin_stop(fault, lim);
            return;
        }
        let at = f64::from(self.start_at_us.unwrap_or(0)) * 1e3;
        let s0 = (from_master_ns - at) * 1e-9;
        let plan = Stop::new(
            State {
                p: s0,
                v: 1.0,
                a: 0.0,
            },
            self.cfg.path_stop,
        );
        self.fault = fault;
        self.time_stop = Some((plan, from_master_ns));
        self.mode = Mode::Stopping;
        self.last_status_ns = None; // report at once
    }

    fn begin_stop(&mut self, fault: Fault, lim: StopLimits) {
        if matches!(self.mode, Mode::Stopping | Mode::Stopped) {
            // Keep the first fault; an emergency stop tightens the limits.
            if fault == Fault::EmergencyStop {
                self.fault = fault;
                if let Some(s) = self.stop {
                    self.stop = Some(Stop::new(s.state(), lim));
                    self.mode = Mode::Stopping;
                }
            }
            return;
        }
        self.fault = fault;
        self.stop = Some(Stop::new(self.reference, lim));
        self.time_stop = None;
        self.mode = Mode::Stopping;
        self.queue.clear();
        self.current = None;
        self.last_status_ns = None; // report at once
    }

    /// A stop the drive itself asks for at local time `now_ns` (its own
    /// halt input): along the path while playing, as a master's `Halt`
    /// naming no instant; in joint space otherwise. No fault is reported.
    pub fn halt(&mut self, now_ns: u64) {
        if self.mode == Mode::Playing {
            let from = self.clock.master_ns(now_ns);
            self.begin_path_stop(Fault::None, from);
        } else {
            let lim = self.cfg.stop;
            self.begin_stop(Fault::None, lim);
        }
    }

    /// A fault the drive detected itself at local time `now_ns` (a sensor,
    /// an amplifier): the same stop as a predicate's, and the fault in the
    /// next status frame. `Fault::EmergencyStop` stops with the emergency
    /// limits; `Fault::None` is a [`Self::halt`].
    pub fn raise(&mut self, fault: Fault, now_ns: u64) {
        match fault {
            Fault::None => self.halt(now_ns),
            Fault::EmergencyStop => {
                let lim = self.cfg.estop;
                self.begin_stop(fault, lim);
            }
            _ => {
                let from = self.clock.master_ns(now_ns);
                self.begin_path_stop(fault, from);
            }
        }
    }

    /// Handles one received frame at local time `now_ns` \[ns\].
    pub fn on_frame(&mut self, f: &FdFrame, now_ns: u64) -> Result<(), RxError> {
        if let Some(sec) = self.secure.as_mut() {
            // Authenticated before anything parses it.
            match sec.open(f).map_err(RxError::Auth)? {
                Opened::Session(_) | Opened::Repeat => return Ok(()),
                Opened::Frame => {}
            }
        }
        match decode_with(f, self.trailer())? {
            Message::EmergencyStop { .. } => {
                let lim = self.cfg.estop;
                self.begin_stop(Fault::EmergencyStop, lim);
            }
            Message::Control { cmd, at_us } => match cmd {
                Command::Start => {
                    self.set_start(Some(at_us));
                    if self.mode == Mode::Ready {
                        self.mode = Mode::Playing;
                    }
                }
                Command::Halt => {
                    if self.mode == Mode::Playing {
                        // The master's instant, or now if it names none.
                        let from = if at_us == 0 {
                            self.clock.master_ns(now_ns)
                        } else {
                            f64::from(at_us) * 1e3
                        };
                        self.begin_path_stop(Fault::None, from);
                    } else if self.mode == Mode::Stopping && at_us != 0 {
                        // Already braking (our own fault): join the master's
                        // profile, which differs from ours by a fraction of
                        // a tick at its start.
                        if let Some((plan, start)) = self.time_stop {
                            let from = f64::from(at_us) * 1e3;
                            if (from - start).abs() < 50e6 {
                                self.time_stop = Some((plan.retimed(from, start), from));
                            }
                        }
                    } else {
                        let lim = self.cfg.stop;
                        self.begin_stop(Fault::None, lim);
                    }
                }
                Command::Resume => {
                    if self.mode == Mode::Stopped {
                        self.mode = Mode::Idle;
                        self.fault = Fault::None;
                        self.reset_stream();
                    }
                }
                Command::End => self.ended = true,
            },
            Message::TimeSync { time_ns, .. } => self.clock.sync(time_ns, now_ns),
            Message::Segments(s) => {
                // A new stream begins only when none is loaded (a frame 0
                // while one is loaded is a repetition, handled below).
                let new =
                    s.seq == 0 && s.has_start && matches!(self.mode, Mode::Finished | Mode::Idle);
                return self.read_segments(&s, new);
            }
            Message::Setup(_) => return self.on_setup(f),
            Message::Status(_) => {}
            _ => {}
        }
        Ok(())
    }

    /// A setup frame, in any mode: a complete learned-atoms transfer
    /// replaces the held atoms unless a loaded stream plays with them
    /// (other contents are for other consumers and are ignored).
    fn on_setup(&mut self, f: &FdFrame) -> Result<(), RxError> {
        let trailer = self.trailer();
        match self
            .setup
            .on_frame_with(f, trailer)
            .map_err(RxError::Setup)?
        {
            Progress::Complete { content, .. } if content == SETUP_LEARNED_ATOMS => {
                let Some((_, _, data)) = self.setup.data() else {
                    return Ok(());
                };
                let new = LearnedAtoms::from_bytes(data).map_err(RxError::Atoms)?;
                if self.atoms == Some(new) {
                    return Ok(());
                }
                // A loaded stream that plays the held alphabet keeps it.
                let loaded = matches!(self.mode, Mode::Ready | Mode::Playing | Mode::Stopping);
                let in_use = self.dec.config().and_then(|c| c.atoms);
                if loaded && in_use.is_some() && in_use == self.atoms.map(|a| a.tag) {
                    return Err(RxError::Busy);
                }
                self.atoms = Some(new);
                Ok(())
            }
            _ => Ok(()),
        }
    }

    /// Checks one segment frame and keeps it for decoding (all or nothing).
    /// `new`: the frame 0 of a new stream, checked as a fresh reader would
    /// and applied (the old stream reset) only once it passed, so a refused
    /// one changes nothing.
    fn read_segments(
        &mut self,
        s: &mdlg_wire::msg::Segments<'_>,
        new: bool,
    ) -> Result<(), RxError> {
        if matches!(self.mode, Mode::Stopping | Mode::Stopped) {
            // A stopped joint ignores the rest of the old stream.
            return Ok(());
        }
        let behind = self.reader.next_seq().wrapping_sub(s.seq);
        if !new && behind != 0 && behind < 0x8000 {
            // A repetition of a frame already accepted.
            return Ok(());
        }
        // One pass over the frame: its syntax, this joint's segments in it
        // (rows carry only the joints whose segments end at their start),
        // and whether every atom block is playable.
        let joint = usize::from(self.cfg.joint);
        let mut mine = 0usize;
        let mut atoms_err = None;
        // The check below reuses the row scratch: a row parsed ahead is
        // read again later.
        self.unparse_row();
        if !new && self.pending.is_full() {
            // Make room: decode the oldest frame's rows now.
            let n = self.pending.front_mut().map_or(0, |f| f.rows_left());
            for _ in 0..n {
                self.decode_row();
            }
        }
        let held = self.atoms.as_ref();
        let on_row = |c: &mdlg_core::stream::StreamConfig, row: &Row| {
            mine += usize::from(row.members >> joint & 1);
            if let Err(e) = usable_atoms(c, row, held) {
                atoms_err = atoms_err.or(Some(e));
            }
        };
        // A new stream goes into the slot that is free once the old one is
        // reset.
        let slot = if new {
            self.pending.first_slot()
        } else {
            self.pending.free_slot()
        };
        // Borrowed where it was built (a move is a copy of 120 bytes).
        let res = self.reader.check_as(new, s, &mut self.row, slot, on_row);
        let checked = match &res {
            Ok(c) => c,
            Err(e) => return Err((*e).into()),
        };
        let joints = checked.config().joints;
        if joints <= self.cfg.joint {
            return Err(RxError::NoSuchJoint {
                joints,
                joint: self.cfg.joint,
            });
        }
        if let Some(e) = atoms_err {
            return Err(RxError::Decode(DecodeError::Stream(e)));
        }
        let free = if new { N } else { N - self.queued() };
        if mine > free {
            return Err(RxError::QueueFull { free, rows: mine });
        }
        if new {
            // A `Start` that came before the stream's first frame belongs
            // to this stream.
            let start = (self.mode == Mode::Idle).then_some(self.start_at_us);
            self.reset_stream();
            if let Some(s) = start {
                self.set_start(s);
            }
        }
        let rows = self.pending.free_slot();
        self.reader.commit(checked, rows)?;
        if let Some(st) = rows.start() {
            // Checked: the stream has this joint.
            self.dec
                .start(st)
                .map_err(|e| RxError::Decode(DecodeError::Stream(e)))?;
            self.reference = self.dec.state();
            self.have_reference = true;
            if self.mode == Mode::Idle || self.mode == Mode::Finished {
                self.mode = Mode::Ready;
            }
        }
        if rows.rows_left() > 0 {
            // Room was made above.
            self.pending.push_free_slot();
            self.pending_own += mine;
        }
        self.checked_since_tick = true;
        self.underrun_at = self.coverage() - self.stop_margin;
        if self.mode == Mode::Ready && self.start_at_us.is_some() {
            self.mode = Mode::Playing;
        }
        Ok(())
    }

    /// Decodes the next row of the oldest pending frame, queueing this
    /// joint's segment if it is a member (room was counted when the frame
    /// was accepted).
    fn decode_row(&mut self) {
        if self.parsed.is_none() && !self.parse_row() {
            return;
        }
        self.build_row();
    }

    /// Parses the next row of the oldest pending frame into `row` (true),
    /// keeping the frame's cursor before it in `parsed`.
    fn parse_row(&mut self) -> bool {
        let Some(cfg) = self.dec.config().copied() else {
            return false;
        };
        let members = self.dec.schedule().members();
        let Some(frame) = self.pending.front_mut() else {
            return false;
        };
        let before = frame.cursor();
        // Only the coefficients this joint's segment is built from.
        let need = cfg.pred.needs(usize::from(self.cfg.joint));
        match frame.next_row_with(&cfg, members, &mut self.row, need) {
            None => {
                self.pending.pop_front();
                false
            }
            Some(Ok(())) => {
                self.parsed = Some(before);
                true
            }
            Some(Err(_)) => {
                self.row_failed();
                false
            }
        }
    }

    /// Takes back a parsed row (its frame reads it again), before a frame
    /// check reuses the scratch.
    fn unparse_row(&mut self) {
        if let (Some(c), Some(frame)) = (self.parsed.take(), self.pending.front_mut()) {
            frame.rewind(c);
        }
    }

    /// Builds the parsed row's segment for this joint and queues it.
    fn build_row(&mut self) {
        if self.parsed.take().is_none() {
            return;
        }
        if self.pending.front_mut().is_some_and(|f| f.rows_left() == 0) {
            self.pending.pop_front();
        }
        match self.dec.row(&self.row, self.atoms.as_ref()) {
            Ok(Some(seg)) => {
                self.pending_own = self.pending_own.saturating_sub(1);
                let _ = self.queue.push_back(seg);
            }
            Ok(None) => {}
            Err(_) => self.row_failed(),
        }
    }

    /// A row that does not decode: cannot happen (its frame was checked
    /// with this schedule and configuration); if it did, what was decoded
    /// plays and an underrun stop follows.
    fn row_failed(&mut self) {
        self.parsed = None;
        self.pending.clear();
        self.pending_own = 0;
        let own = self
            .queue
            .back()
            .map_or(f64::NEG_INFINITY, |l| l.t0 + l.dur);
        self.underrun_at = self.underrun_at.min(own - self.stop_margin);
    }

    /// The next segment to play: queued, or decoded now from a pending frame.
    fn next_segment(&mut self) -> Option<Segment> {
        loop {
            if let Some(s) = self.queue.pop_front() {
                return Some(s);
            }
            if self.pending.is_empty() {
                return None;
            }
            self.decode_row();
        }
    }

    /// What the accepted rows cover: the earliest end among every joint's
    /// segments (every joint reads every row's spans, so all joints see the
    /// same and brake together) and this joint's own last one.
    fn coverage(&self) -> f64 {
        if self.reader.config().is_none() {
            return f64::NEG_INFINITY;
        }
        let sched = self.reader.schedule();
        let own = sched.end(usize::from(self.cfg.joint));
        self.dec.time(own.min(sched.start()))
    }

    fn reset_stream(&mut self) {
        self.parsed = None;
        self.reader.reset();
        self.dec.reset(0.0);
        self.queue.clear();
        self.pending.clear();
        self.pending_own = 0;
        self.current = None;
        self.set_start(None);
        self.ended = false;
        self.stop = None;
        self.underrun_at = f64::NEG_INFINITY;
    }

    fn set_start(&mut self, at_us: Option<u32>) {
        self.start_at_us = at_us;
        self.start_ns = at_us.map_or(0.0, |at| f64::from(at) * 1e3);
    }

    /// Stream time \[s\] at local time `now_ns`, once started.
    pub fn stream_time(&self, now_ns: u64) -> Option<f64> {
        self.start_at_us?;
        Some(stream_seconds(&self.clock, self.start_ns, now_ns))
    }

    /// One servo tick at local time `now_ns` \[ns\] with the drive's
    /// feedback (`None` before the drive reports).
    pub fn tick(&mut self, now_ns: u64, fb: Option<Feedback>) -> Tick {
        let last_tick_ns = self.last_tick_ns.replace(now_ns);
        if !self.have_reference {
            if let Some(fb) = fb {
                self.reference = State {
                    p: fb.position,
                    v: 0.0,
                    a: 0.0,
                };
                self.have_reference = true;
            }
        }
        if !self.pending.is_empty() && !self.checked_since_tick {
            // Half a row of an accepted frame per tick, ahead of need (its
            // parse, then its segment), unless this period already checked
            // a frame (playback still decodes at once what it needs now).
            if self.parsed.is_some() {
                self.build_row();
            } else {
                self.parse_row();
            }
        }
        self.checked_since_tick = false;
        match self.mode {
            Mode::Playing => self.play(now_ns, last_tick_ns),
            Mode::Stopping if self.time_stop.is_some() => self.brake(now_ns),
            Mode::Stopping => {
                if let Some(s) = self.stop.as_mut() {
                    let dt = last_tick_ns.map_or(0.0, |l| now_ns.saturating_sub(l) as f64 * 1e-9);
                    self.reference = s.step(dt);
                    if s.done() {
                        self.mode = Mode::Stopped;
                    }
                } else {
                    self.mode = Mode::Stopped;
                }
            }
            Mode::Idle | Mode::Ready | Mode::Finished | Mode::Stopped => {
                self.reference.v = 0.0;
                self.reference.a = 0.0;
            }
        }
        if let Some(fb) = fb {
            self.last_position = fb.position;
            self.following_error = self.reference.p - fb.position;
            if matches!(self.mode, Mode::Playing | Mode::Ready | Mode::Finished) {
                let l = self.cfg.limits;
                let fault = if !within(abs(self.following_error), l.following_error) {
                    Some(Fault::FollowingError)
                } else if !within(abs(fb.velocity), l.velocity) {
                    Some(Fault::Velocity)
                } else if !within(abs(fb.torque), l.torque) {
                    Some(Fault::Torque)
                } else if !(within(l.position.0, fb.position) && within(fb.position, l.position.1))
                {
                    Some(Fault::Position)
                } else {
                    None
                };
                if let Some(f) = fault {
                    let from = self.clock.master_ns(now_ns);
                    self.begin_path_stop(f, from);
                }
            }
        }
        // Never hand out a non-finite reference.
        if !(self.reference.p.is_finite()
            && self.reference.v.is_finite()
            && self.reference.a.is_finite())
        {
            self.reference = State {
                p: if self.last_position.is_finite() {
                    self.last_position
                } else {
                    0.0
                },
                v: 0.0,
                a: 0.0,
            };
            self.mode = Mode::Stopped;
            self.stop = None;
        }
        let status = self.status_due(now_ns);
        Tick {
            reference: self.reference,
            mode: self.mode,
            fault: self.fault,
            status,
        }
    }

    /// One tick of a path stop: the braked stream time, the segments
    /// evaluated there with the chain rule (v = q'·ṡ, a = q''·ṡ² + q'·s̈).
    fn brake(&mut self, now_ns: u64) {
        let Some((plan, start)) = self.time_stop else {
            return;
        };
        let tau = (self.clock.master_ns(now_ns) - start) * 1e-9;
        let done = tau >= plan.duration();
        // max/min, not clamp: `f64::clamp` with a run-time bound keeps an
        // assert whose message formats floats (8 kB of flash on an M3).
        let st = plan.state_at(tau.max(0.0).min(plan.duration()));
        let (s, sd, sdd) = if done {
            (st.p, 0.0, 0.0)
        } else {
            (st.p, st.v, st.a)
        };
        loop {
            if self.current.is_none() {
                self.current = self.next_segment().map(Current::new);
            }
            let Some(cur) = self.current else {
                if self.ended {
                    // The stream ended inside the stop: hold its end.
                    self.reference.v = 0.0;
                    self.reference.a = 0.0;
                    self.time_stop = None;
                    self.mode = Mode::Stopped;
                } else {
                    // Nothing to brake along: stop in joint space.
                    let lim = self.cfg.stop;
                    let fault = self.fault;
                    self.mode = Mode::Playing; // let begin_stop take over
                    self.begin_stop(fault, lim);
                }
                return;
            };
            let last = self.queue.is_empty() && self.pending.is_empty();
            if s < cur.end || (last && self.ended && s <= cur.end) {
                let q = cur.state_at(s);
                self.reference = State {
                    p: q.p,
                    v: q.v * sd,
                    a: q.a * sd * sd + q.v * sdd,
                };
                break;
            }
            self.current = None;
        }
        if done {
            self.reference.v = 0.0;
            self.reference.a = 0.0;
            self.time_stop = None;
            self.stop = None;
            self.mode = Mode::Stopped;
        }
    }

    fn play(&mut self, now_ns: u64, last_tick_ns: Option<u64>) {
        let Some(t) = self.stream_time(now_ns) else {
            return;
        };
        // The coming ticks, if they keep this one's period.
        let period = last_tick_ns.map_or(0, |l| now_ns.saturating_sub(l));
        if t < 0.0 {
            return; // before the start: hold the start state
        }
        loop {
            if self.current.is_none() {
                self.current = self.next_segment().map(Current::new);
            }
            // By reference: a copy of the current segment would cost more
            // than evaluating it.
            let Some(cur) = &mut self.current else {
                // Nothing to play.
                if self.ended {
                    self.mode = Mode::Finished;
                    self.reference.v = 0.0;
                    self.reference.a = 0.0;
                } else {
                    let lim = self.cfg.stop;
                    self.begin_stop(Fault::Underrun, lim);
                }
                return;
            };
            if t < cur.end {
                self.reference = if period == 0 {
                    cur.state_at(t)
                } else {
                    let (clock, start_ns) = (&self.clock, self.start_ns);
                    cur.state_ahead(t, |k| {
                        let later = now_ns.saturating_add(period.saturating_mul(k as u64));
                        stream_seconds(clock, start_ns, later)
                    })
                };
                if !self.ended {
                    // Brake in time: the stream must cover the stream time
                    // a path stop travels (`underrun_at`, kept by frame reads).
                    if t > self.underrun_at {
                        let from = self.clock.master_ns(now_ns);
                        self.begin_path_stop(Fault::Underrun, from);
                    }
                }
                return;
            }
            // Past this segment: its end state is the next one's start.
            self.reference = cur.end_state();
            self.current = None;
            if self.queue.is_empty() && self.pending.is_empty() && self.ended {
                self.mode = Mode::Finished;
                self.reference.v = 0.0;
                self.reference.a = 0.0;
                return;
            }
        }
    }

    fn status_due(&mut self, now_ns: u64) -> Option<FdFrame> {
        let p = u64::from(self.cfg.status_period_us) * 1000;
        if p == 0 {
            return None;
        }
        if let Some(l) = self.last_status_ns {
            if now_ns < l + p {
                return None;
            }
        }
        self.last_status_ns = Some(now_ns);
        let clamp = |x: f64| -> i32 {
            if x.is_finite() {
                x.clamp(i32::MIN as f64, i32::MAX as f64) as i32
            } else {
                i32::MAX
            }
        };
        let trailer = self.trailer();
        let auth_rejected = self.secure.as_ref().map_or(0, |s| {
            let st = s.stats();
            st.rejected.saturating_add(st.stale_sessions).min(0xffff) as u16
        });
        let f = encode_with(
            &Message::Status(Status {
                joint: self.cfg.joint & 15,
                fault: self.fault,
                buffer: self.queued().min(255) as u8,
                next_seq: self.reader.next_seq() as u8,
                started: self.start_at_us.is_some(),
                ended: self.ended,
                position_urad: clamp(self.reference.p * 1e6),
                following_error_nrad: clamp(self.following_error * 1e9),
                auth_rejected,
            }),
            trailer,
        )
        .ok()?;
        match self.secure.as_mut() {
            // No session yet: nothing the master could check.
            Some(sec) => sec.seal(&f).ok(),
            None => Some(f),
        }
    }
}

/// `x ≤ limit`, false when either is NaN (a NaN measurement trips the
/// predicate).
fn within(x: f64, limit: f64) -> bool {
    x <= limit
}

#[cfg(test)]
mod tests {
    use super::*;
    use mdlg_core::poly::Continuity;

    /// A tick's state through the look-ahead is the single evaluation's at
    /// its τ, bit for bit, whether the coming ticks came as predicted (the
    /// look-ahead's lanes), late, early, or at a repeated instant.
    #[test]
    fn the_look_ahead_returns_the_single_evaluation_bit_for_bit() {
        let mut next = crate::xorshift(0x9E37_79B9_7F4A_7C15);
        let mut f = move || (next() >> 11) as f64 / (1u64 << 53) as f64;
        let bits = |s: State| [s.p.to_bits(), s.v.to_bits(), s.a.to_bits()];
        let (mut hits, mut misses) = (0, 0);
        for case in 0..200 {
            let dur = 0.05 + 2.0 * f();
            let start = State {
                p: f() - 0.5,
                v: f() - 0.5,
                a: f() - 0.5,
            };
            let cont = [Continuity::C0, Continuity::C1, Continuity::C2][case % 3];
            let mut seg = Segment::hold(10.0 * f(), dur, start, cont);
            seg.n = 3 + (f() * 15.0) as usize;
            for c in &mut seg.c[..seg.n] {
                *c = 0.2 * (f() - 0.5);
            }
            if case % 4 == 1 {
                seg.warp = 0.4 * (f() - 0.5);
            }
            let mut cur = Current::new(seg);
            let h = 1e-3 * (0.5 + f());
            let mut t = seg.t0 + 0.01 * f();
            while t < cur.end {
                let got = cur.state_ahead(t, |k| t + k as f64 * h);
                assert_eq!(bits(got), bits(cur.state_at(t)), "case {case} at {t}");
                if AHEAD > 1 {
                    let key = cur.tau(t).to_bits();
                    if cur.ahead.tau[0] == key {
                        misses += 1;
                    } else {
                        hits += 1;
                    }
                }
                // Mostly the predicted period; sometimes a jittered tick,
                // a repeated one, or one a period skipped.
                t += match (f() * 10.0) as u32 {
                    0 => h * (1.0 + 0.01 * (f() - 0.5)),
                    1 => 0.0,
                    2 => 2.0 * h,
                    _ => h,
                };
            }
        }
        if AHEAD > 1 {
            assert!(hits > misses && misses > 0, "{hits} hits, {misses} misses");
        }
    }
}
