//! The master state machine. See the crate documentation for the loop that
//! drives it.

use alloc::collections::{BTreeMap, VecDeque};
use alloc::vec::Vec;

use mdlg_core::encoder::{encode, EncodeError, Encoded, EncoderParams, OnlineEncoder};
use mdlg_core::math::round;
use mdlg_core::stream::{Row, Schedule, StartRecord, MAX_JOINTS};
use mdlg_core::Trajectory;
use mdlg_wire::msg::{self, Command, DecodeError, Fault, Message, SegmentPacker};
use mdlg_wire::{FdFrame, FrameError};

use crate::config::MasterConfig;
use mdlg_secure::{AuthError, Secure, ID_SESSION, TRAILER};

/// What a frame handed out by [`Master::poll_transmit`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TxKind {
    /// Segment frame `seq`, first time out.
    Segment(u16),
    /// Segment frame `seq` again (go-back-N after an acknowledgement timeout).
    Resend(u16),
    /// `Start` (the first copy or a repetition).
    Start,
    /// `End` (the first copy or a repetition).
    End,
    /// A time sync.
    TimeSync,
    /// A `Halt` naming the instant the stop began.
    Halt,
    /// An emergency stop.
    EmergencyStop,
    /// `Resume`: stopped joints clear and wait for a new stream.
    Resume,
    /// The secured mode's session announcement ([`Master::secure`]).
    Session,
}

/// A frame to put on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Transmit {
    /// The frame.
    pub frame: FdFrame,
    /// When it should go out on the master's clock \[ns\] (≤ the `now` it
    /// was polled at; a bus driver that queues by instant uses it, one that
    /// sends at once ignores it).
    pub at_ns: u64,
    /// When it must be on the bus for the joints to play on time \[ns\]
    /// (segment frames and the first `Start`).
    pub deadline_ns: Option<u64>,
    /// What it is.
    pub kind: TxKind,
    /// Where it came from, so [`Master::requeue`] can put it back.
    key: Key,
    /// The segment frame's previous send instant, restored by a requeue.
    prev_sent: Option<u64>,
}

/// Something the controller should know.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// A joint reported a fault (once per change of its fault code).
    JointFault {
        /// Joint index.
        joint: u8,
        /// The fault.
        fault: Fault,
        /// When its status frame arrived \[ns\].
        at_ns: u64,
    },
    /// The master began a halt (a joint's fault, [`Master::halt`]): every
    /// joint brakes stream time from `from_ns`, along the path.
    Halting {
        /// Master instant the braking starts from \[ns\].
        from_ns: u64,
        /// Stream time there \[s\].
        stream_time_s: f64,
    },
    /// The halt's braking profile has run out: the arm stands on the path.
    StopCompleted {
        /// Master instant the stop ended \[ns\].
        at_ns: u64,
        /// Stream time (position along the path) where it stands \[s\].
        stream_time_s: f64,
    },
    /// A segment frame is not acknowledged by every joint when a joint
    /// lacking it brakes: its first row is less than a path stop (plus
    /// [`MasterConfig::underrun_margin_ns`]) ahead of playback, or playback
    /// starts, and one acknowledgement timeout has passed since it first
    /// went out. The master keeps resending; a joint that gets it before
    /// braking plays on, one that does not stops along the path and reports
    /// `Underrun`, which halts the others.
    UnderrunForeseen {
        /// The frame.
        seq: u16,
        /// When its first row starts \[ns\].
        deadline_ns: u64,
    },
    /// Every joint acknowledged every segment frame and stream time has
    /// passed the stream's end: the move is played.
    AllPlayed {
        /// Master instant of the stream's end \[ns\].
        at_ns: u64,
    },
    /// A node raised an emergency stop (the master then sends no segment).
    EmergencyStop {
        /// The raising node.
        source: u8,
    },
}

/// Counters. Rejected frames are counted here and change nothing else.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Stats {
    /// Frames handed out (requeued ones not counted).
    pub frames_sent: u64,
    /// Segment frames sent for the first time.
    pub segment_frames: u64,
    /// Segment frames sent again.
    pub retransmissions: u64,
    /// Time syncs sent.
    pub time_syncs: u64,
    /// Control frames sent (Start, End, Halt).
    pub controls: u64,
    /// Status frames taken.
    pub status_frames: u64,
    /// Status frames whose acknowledgement was older than one taken before
    /// (a late frame): the acknowledgement is ignored, the fault is not.
    pub acks_backwards: u64,
    /// Frames rejected: undecodable bytes.
    pub undecodable: u64,
    /// Frames rejected: a status from a joint the stream does not have.
    pub unknown_joint: u64,
    /// Status frames whose acknowledgement names a frame never sent (a
    /// joint still on the previous stream, before the new stream's first
    /// frame reaches it): the acknowledgement is ignored, the fault is not.
    pub ack_unsent: u64,
    /// Frames rejected: a message a master does not take (another master's
    /// segment, control or sync frames on the bus, setup frames).
    pub not_for_master: u64,
    /// Frames rejected in the secured mode: failed authentication (forged,
    /// replayed, of another session, unsecured).
    pub auth_rejected: u64,
}

/// Why [`Master::on_frame`] refused a frame (counted in [`Stats`], state
/// untouched).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum RxError {
    /// The bytes do not decode.
    #[error("frame: {0}")]
    Decode(#[from] DecodeError),
    /// A status frame from a joint index at or beyond the joint count.
    #[error("status from joint {joint}; the master has {joints}")]
    UnknownJoint {
        /// The joint named.
        joint: u8,
        /// Joints configured.
        joints: u8,
    },
    /// A message the master does not take (identifier given).
    #[error("identifier {0:#05x} is not for the master")]
    NotForMaster(u16),
    /// Secured mode: the frame failed authentication.
    #[error("authentication: {0}")]
    Auth(AuthError),
}

/// Why the master could not take a stream.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum MasterError {
    /// The encoder refused the trajectory or a sample.
    #[error("encoder: {0}")]
    Encode(#[from] EncodeError),
    /// A frame could not be built.
    #[error("frame: {0}")]
    Frame(#[from] FrameError),
    /// The segment frames do not fit the configured bus.
    #[error("{len}-byte segment frames do not fit this bus ({max} bytes at most)")]
    FrameTooLong {
        /// Payload bytes of a segment frame.
        len: usize,
        /// Largest payload of the bus.
        max: usize,
    },
    /// The trajectory's joint count differs from the master's.
    #[error("trajectory has {found} joints, the master {expected}")]
    Joints {
        /// Joints configured.
        expected: u8,
        /// Joints in the trajectory.
        found: usize,
    },
    /// A stream is loaded and not played out yet: one at a time.
    #[error("a stream is already loaded")]
    Busy,
    /// The joints were halted or emergency-stopped: [`Master::resume`]
    /// first.
    #[error("halted: resume before a new stream")]
    Halted,
    /// No online stream to push samples to or finish.
    #[error("no online stream")]
    NotOnline,
    /// Joint count 0 or above the stream format's 8, or an invalid config.
    #[error("bad master configuration")]
    BadConfig,
    /// A segment frame sequence number would wrap (65,536 frames: 3.5 MB
    /// of rows in one stream).
    #[error("stream longer than 65,536 segment frames")]
    TooLong,
    /// The secured mode could not open its session.
    #[error("secured mode: {0}")]
    Auth(AuthError),
}

/// Position of a planned frame: instant, then planning order (ties go out
/// in the order they were planned).
type Key = (u64, u64);

#[derive(Debug, Clone, Copy, PartialEq)]
struct Planned {
    frame: FdFrame,
    deadline_ns: Option<u64>,
    kind: TxKind,
}

#[derive(Debug, Clone, PartialEq)]
struct Halt {
    /// Master instant named in the Halt \[µs\].
    at_us: u32,
    /// First copy's instant, once sent.
    first_ns: Option<u64>,
    sent: u8,
    /// Emergency stop rather than halt.
    estop: bool,
    completed: bool,
}

/// Rows still to be packed from an online encoder.
struct Online {
    /// Taken by [`Master::finish_online`].
    enc: Option<OnlineEncoder>,
    packer: Option<SegmentPacker>,
    /// Rows the encoder emitted, not yet given to the packer.
    rows: Vec<Row>,
    start_ns: u64,
}

impl core::fmt::Debug for Online {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Online")
            .field("packer", &self.packer)
            .field("rows", &self.rows.len())
            .finish_non_exhaustive()
    }
}

/// One stream's transfer state.
#[derive(Debug)]
struct Stream {
    start_ns: u64,
    tick_s: f64,
    /// Rows packed so far, advanced frame by frame (deadlines).
    sched: Schedule,
    /// Rows packed into the frame being filled (online), in order.
    unframed: VecDeque<Row>,
    frames: Vec<FdFrame>,
    deadlines: Vec<u64>,
    sent_at: Vec<Option<u64>>,
    /// When each frame first went out.
    first_sent: Vec<Option<u64>>,
    /// Frames sent at least once (they go out in order).
    sent: u16,
    acked: [u16; MAX_JOINTS],
    /// Earliest instant the next segment frame may go out.
    slot_ns: u64,
    /// Every frame is planned and `End` with them.
    complete: bool,
    /// Latest planned instant of a segment frame.
    last_segment_ns: u64,
    end_ns: Option<u64>,
    next_refresh_ns: u64,
    /// When `Start` / `End` first went out.
    start_sent_ns: Option<u64>,
    end_sent_ns: Option<u64>,
    /// Joints whose status acknowledges `Start` / `End` (bit j): the
    /// refreshes go out only while one does not.
    started: u8,
    ended: u8,
    warned: Option<u16>,
    played: bool,
    encoded: Option<Encoded>,
}

/// The controller side of the MDLg segment protocol. Sans-IO: every call
/// takes the master's clock `now_ns` and nothing reads a clock.
#[derive(Debug)]
pub struct Master {
    cfg: MasterConfig,
    joints: u8,
    order: u64,
    plan: BTreeMap<Key, Planned>,
    urgent: VecDeque<Transmit>,
    next_sync_ns: u64,
    sync_seq: u8,
    /// Syncs left at the settling period, the period after the last sync,
    /// and when the last went out \[ns\].
    sync_settling: u8,
    sync_gap_ns: u64,
    last_sync_ns: Option<u64>,
    stream: Option<Stream>,
    online: Option<Online>,
    halt: Option<Halt>,
    faults: [Fault; MAX_JOINTS],
    events: VecDeque<Event>,
    stats: Stats,
    /// The secured mode, when a key is provisioned.
    secure: Option<Secure>,
}

const URGENT: Key = (0, 0);

/// A control frame, with `trailer` bytes left for the secured mode.
fn control(cmd: Command, at_us: u32, trailer: usize) -> FdFrame {
    // An 8-byte control frame always encodes (16 bytes with a trailer).
    msg::encode_with(&Message::Control { cmd, at_us }, trailer).expect("a control frame is 8 bytes")
}

impl Master {
    /// A master for `joints` joints (1 ..= 8).
    pub fn new(cfg: MasterConfig, joints: u8) -> Result<Self, MasterError> {
        if joints == 0 || usize::from(joints) > MAX_JOINTS || !cfg.is_valid() {
            return Err(MasterError::BadConfig);
        }
        Ok(Self {
            cfg,
            joints,
            order: 1,
            plan: BTreeMap::new(),
            urgent: VecDeque::new(),
            next_sync_ns: 0,
            sync_seq: 0,
            sync_settling: cfg.sync_settle,
            sync_gap_ns: cfg.sync_period_ns,
            last_sync_ns: None,
            stream: None,
            online: None,
            halt: None,
            faults: [Fault::None; MAX_JOINTS],
            events: VecDeque::new(),
            stats: Stats::default(),
            secure: None,
        })
    }

    /// Turns the secured mode on (`mdlg_secure`, `docs/security.md`) and
    /// opens session `session` (above every session the joints accepted
    /// before; keep the last one in non-volatile memory) with a fresh
    /// random `nonce`: its announcement goes out at `now_ns` and twice more
    /// 5 ms apart (a joint that holds it recognises the copies and changes nothing). From
    /// then on every frame the master sends is sealed (segment frames leave
    /// the trailer's 8 bytes: 52 bytes of rows in a full frame instead of
    /// 60) and it takes only status frames sealed in this session. Call
    /// before loading a stream.
    pub fn secure(
        &mut self,
        now_ns: u64,
        key: mdlg_secure::Key,
        session: u32,
        nonce: [u8; 8],
    ) -> Result<(), MasterError> {
        self.check_free()?;
        let mut sec = Secure::new(key, session.saturating_sub(1));
        let f = sec.announce(session, nonce).map_err(MasterError::Auth)?;
        for k in 0..3 {
            self.schedule(now_ns + k * 5_000_000, f, None, TxKind::Session);
        }
        // A sync queued behind the announcement would go out later than
        // its stamp says: the first one waits 1 ms.
        self.next_sync_ns = self.next_sync_ns.max(now_ns + 1_000_000);
        self.secure = Some(sec);
        Ok(())
    }

    /// Whether the secured mode is on.
    pub fn is_secure(&self) -> bool {
        self.secure.is_some()
    }

    fn trailer(&self) -> usize {
        if self.secure.is_some() {
            TRAILER
        } else {
            0
        }
    }

    /// `f` (built with the trailer's bytes) sealed; the announcement is
    /// sealed already.
    fn seal(&mut self, f: FdFrame) -> FdFrame {
        let Some(sec) = self.secure.as_mut() else {
            return f;
        };
        if f.id() == ID_SESSION {
            return f;
        }
        // Unsealable (counter exhausted): sent as it is, which the joints
        // refuse; a new session is needed.
        sec.seal(&f).unwrap_or(f)
    }

    /// The configuration.
    pub fn config(&self) -> &MasterConfig {
        &self.cfg
    }

    /// Counters.
    pub fn stats(&self) -> &Stats {
        &self.stats
    }

    /// The stream's encoding, for an offline stream or a finished online one.
    pub fn encoded(&self) -> Option<&Encoded> {
        self.stream.as_ref().and_then(|s| s.encoded.as_ref())
    }

    /// The segment frames built so far, by sequence number.
    pub fn segment_frames(&self) -> &[FdFrame] {
        self.stream.as_ref().map_or(&[], |s| &s.frames)
    }

    /// Each joint's acknowledgement: every frame before it has been accepted.
    pub fn acknowledged(&self) -> &[u16] {
        match &self.stream {
            Some(s) => &s.acked[..usize::from(self.joints)],
            None => &[],
        }
    }

    /// Whether a halt or emergency stop was begun.
    pub fn halted(&self) -> bool {
        self.halt.is_some()
    }

    fn frame_ns(&self, f: &FdFrame) -> u64 {
        self.cfg.link.phy.frame_ns(f).unwrap_or(200_000)
    }

    fn at(start_ns: u64, t_s: f64) -> u64 {
        start_ns + round(t_s * 1e9) as u64
    }

    fn schedule(&mut self, at_ns: u64, frame: FdFrame, deadline_ns: Option<u64>, kind: TxKind) {
        self.plan.insert(
            (at_ns, self.order),
            Planned {
                frame,
                deadline_ns,
                kind,
            },
        );
        self.order += 1;
    }

    fn check_free(&self) -> Result<(), MasterError> {
        if self.halt.is_some() {
            // The joints stand stopped and refuse a stream until `Resume`.
            return Err(MasterError::Halted);
        }
        if self.online.is_some() {
            return Err(MasterError::Busy);
        }
        match &self.stream {
            Some(s) if !s.played => Err(MasterError::Busy),
            _ => Ok(()),
        }
    }

    fn new_stream(&self, start: &StartRecord, start_ns: u64) -> Stream {
        Stream {
            start_ns,
            tick_s: start.config.tick(),
            sched: Schedule::new(start.config.joints),
            unframed: VecDeque::new(),
            frames: Vec::new(),
            deadlines: Vec::new(),
            sent_at: Vec::new(),
            first_sent: Vec::new(),
            sent: 0,
            acked: [0; MAX_JOINTS],
            slot_ns: 0,
            complete: false,
            last_segment_ns: 0,
            end_ns: None,
            next_refresh_ns: self.cfg.control_refresh_ns,
            start_sent_ns: None,
            end_sent_ns: None,
            started: 0,
            ended: 0,
            warned: None,
            played: false,
            encoded: None,
        }
    }

    /// Encodes a whole trajectory with `params` and plans its transfer so
    /// that its first sample plays at `start_ns` on the master's clock.
    /// Every segment frame goes out as early as [`MasterConfig::lead_ns`]
    /// allows, back to back, each with the deadline of its first row.
    pub fn play(
        &mut self,
        traj: &Trajectory,
        params: &EncoderParams,
        start_ns: u64,
    ) -> Result<&Encoded, MasterError> {
        if traj.joints() != usize::from(self.joints) {
            return Err(MasterError::Joints {
                expected: self.joints,
                found: traj.joints(),
            });
        }
        self.check_free()?;
        let enc = encode(traj, params)?;
        self.play_encoded(enc, start_ns)?;
        Ok(self.encoded().expect("just loaded"))
    }

    /// Plans the transfer of an encoding made elsewhere (see [`Self::play`]).
    pub fn play_encoded(&mut self, enc: Encoded, start_ns: u64) -> Result<(), MasterError> {
        if enc.start.config.joints != self.joints {
            return Err(MasterError::Joints {
                expected: self.joints,
                found: usize::from(enc.start.config.joints),
            });
        }
        self.check_free()?;
        let mut frames = Vec::new();
        let n = msg::pack_stream_with_trailer(&enc.start, &enc.rows, self.trailer(), |f| {
            frames.push(f)
        })?;
        if n == u16::MAX {
            return Err(MasterError::TooLong);
        }
        let max = self.cfg.link.phy.max_payload();
        if let Some(f) = frames.iter().find(|f| f.data().len() > max) {
            return Err(MasterError::FrameTooLong {
                len: f.data().len(),
                max,
            });
        }
        self.reset_for_stream();
        let mut s = self.new_stream(&enc.start, start_ns);
        let mut row_i = 0usize;
        let mut planned = Vec::with_capacity(frames.len());
        for f in frames {
            let nrows = usize::from(f.data()[3]);
            let needed = Self::at(start_ns, s.sched.start() as f64 * s.tick_s);
            for r in &enc.rows[row_i..(row_i + nrows).min(enc.rows.len())] {
                s.sched.advance(r);
            }
            row_i += nrows;
            planned.push((f, needed));
        }
        s.encoded = Some(enc);
        s.complete = true;
        self.stream = Some(s);
        for (f, needed) in planned {
            self.plan_segment(f, needed, 0);
        }
        // Control frames go out after the segment frames they follow,
        // never at a time-sync instant (a sync queued behind them would
        // arrive late); planned after every segment frame, so a segment
        // frame planned for the same instant goes first.
        self.plan_start();
        self.plan_end();
        for i in 1..=u64::from(self.cfg.control_repeats) {
            let d = i * self.cfg.control_repeat_ns;
            self.plan_start_repeat(d);
            self.plan_end_repeat(d);
        }
        Ok(())
    }

    fn reset_for_stream(&mut self) {
        // The joints' clocks settle again (one may have rebooted or joined):
        // fast syncs from one settling period after the last.
        self.sync_settling = self.cfg.sync_settle;
        self.sync_gap_ns = self.cfg.sync_period_ns;
        if let Some(l) = self.last_sync_ns {
            self.next_sync_ns = self.next_sync_ns.min(l + self.cfg.sync_period_ns);
        }
        self.halt = None;
        self.faults = [Fault::None; MAX_JOINTS];
        self.plan
            .retain(|_, p| matches!(p.kind, TxKind::TimeSync | TxKind::Session));
    }

    /// Plans segment frame `f` (the next sequence number), needed at `needed`.
    fn plan_segment(&mut self, f: FdFrame, needed: u64, now_ns: u64) {
        let lead = self.cfg.lead_ns;
        let dur = self.frame_ns(&f);
        let Some(s) = self.stream.as_mut() else {
            return;
        };
        let seq = s.frames.len() as u16;
        let send = needed.saturating_sub(lead).max(s.slot_ns).max(now_ns);
        s.slot_ns = send + dur;
        s.frames.push(f);
        s.deadlines.push(needed);
        s.sent_at.push(None);
        s.first_sent.push(None);
        s.last_segment_ns = s.last_segment_ns.max(send);
        self.schedule(send, f, Some(needed), TxKind::Segment(seq));
    }

    /// The instant after frame `i` has been on the bus, as planned.
    fn after_frame(&self, seq: usize) -> u64 {
        let Some(s) = &self.stream else { return 0 };
        let f = s.frames[seq];
        let at = self
            .plan
            .iter()
            .find(|(_, p)| p.kind == TxKind::Segment(seq as u16))
            .map_or(s.sent_at[seq].unwrap_or(0), |(k, _)| k.0);
        at + self.frame_ns(&f)
    }

    fn start_us(&self) -> u32 {
        self.stream
            .as_ref()
            .map_or(0, |s| (s.start_ns / 1000) as u32)
    }

    fn plan_start(&mut self) {
        let after_first = self.after_frame(0);
        let start_ns = self.stream.as_ref().map_or(0, |s| s.start_ns);
        let f = control(Command::Start, self.start_us(), self.trailer());
        self.schedule(after_first, f, Some(start_ns), TxKind::Start);
    }

    fn plan_start_repeat(&mut self, d: u64) {
        let after_first = self.after_frame(0);
        let f = control(Command::Start, self.start_us(), self.trailer());
        self.schedule(after_first + d, f, None, TxKind::Start);
    }

    fn last_end(&self) -> u64 {
        let n = self.stream.as_ref().map_or(0, |s| s.frames.len());
        if n == 0 {
            0
        } else {
            self.after_frame(n - 1)
        }
    }

    fn plan_end(&mut self) {
        let last = self.last_end();
        let f = control(Command::End, (last / 1000) as u32, self.trailer());
        self.schedule(last, f, None, TxKind::End);
    }

    fn plan_end_repeat(&mut self, d: u64) {
        let last = self.last_end() + d;
        let f = control(Command::End, (last / 1000) as u32, self.trailer());
        self.schedule(last, f, None, TxKind::End);
    }

    /// Starts an online stream: samples come from a planner as it emits
    /// them ([`Self::push_sample`]), the first sample plays at `start_ns`.
    ///
    /// Bounded delay: [`OnlineEncoder`] emits a row once
    /// `params.max_ticks` ticks of input lie beyond its start, and the row
    /// is needed when playback reaches its start. A sample for stream time
    /// `t` must therefore be pushed by `start_ns + t − max_ticks·tick −
    /// lead`, where `lead` covers the frame's time on the bus and its
    /// retries (tens of ms): with the default 4096 ticks at 1 ms the planner
    /// runs about 4.1 s ahead of playback; `max_ticks = 250` makes it
    /// 0.25 s for some more bits. A frame is sent when it is full or when
    /// its first row is needed within [`MasterConfig::lead_ns`], whichever
    /// is first. Predictors are off online (they need the whole move).
    pub fn begin_online(
        &mut self,
        params: &EncoderParams,
        start_ns: u64,
    ) -> Result<(), MasterError> {
        self.check_free()?;
        let max = self.cfg.link.phy.max_payload();
        if max < 64 {
            return Err(MasterError::FrameTooLong { len: 64, max });
        }
        self.reset_for_stream();
        self.stream = None;
        self.online = Some(Online {
            enc: Some(OnlineEncoder::new(usize::from(self.joints), *params)),
            packer: None,
            rows: Vec::new(),
            start_ns,
        });
        Ok(())
    }
}

impl Master {
    /// Adds one planner sample (time \[s\] from the stream's first sample,
    /// one position per joint \[rad\]) to the online stream; rows that are
    /// final are packed, full frames planned. On an encoder error nothing
    /// already accepted is lost: the rows emitted before it stay planned.
    pub fn push_sample(&mut self, now_ns: u64, t: f64, q: &[f64]) -> Result<(), MasterError> {
        let Some(on) = self.online.as_mut() else {
            return Err(MasterError::NotOnline);
        };
        let Some(enc) = on.enc.as_mut() else {
            return Err(MasterError::NotOnline);
        };
        let r = enc.push(t, q, &mut on.rows);
        self.take_online_rows(now_ns, None)?;
        r.map_err(MasterError::Encode)
    }

    /// Ends the online stream: the remaining rows are encoded, packed and
    /// planned, then `End`. If the encoder fails here, what was planned
    /// still goes out but `End` does not: the joints brake along the path
    /// where the rows end (an underrun, which halts them all) rather than
    /// hold a state the stream never reached at rest.
    pub fn finish_online(&mut self, now_ns: u64) -> Result<(), MasterError> {
        let Some(enc) = self.online.as_mut().and_then(|o| o.enc.take()) else {
            return Err(MasterError::NotOnline);
        };
        let res = {
            let on = self.online.as_mut().expect("online");
            enc.finish(&mut on.rows)
        };
        // A stream of fewer samples than the online encoder needs to start
        // gets its start record from the whole encoding.
        let start = res.as_ref().ok().map(|e| e.start);
        self.take_online_rows(now_ns, start)?;
        let mut on = self.online.take().expect("online");
        let encoded = res?;
        if let Some(mut p) = on.packer.take() {
            let mut out = Vec::new();
            p.flush(|f| out.push(f))?;
            for f in out {
                self.online_frame(f, now_ns);
            }
        }
        if let Some(s) = self.stream.as_mut() {
            s.complete = true;
            s.encoded = Some(encoded);
        }
        self.plan_end_online(now_ns);
        Ok(())
    }

    fn plan_end_online(&mut self, now_ns: u64) {
        let last = self.last_end().max(now_ns);
        for i in 0..=u64::from(self.cfg.control_repeats) {
            let at = last + i * self.cfg.control_repeat_ns;
            let f = control(Command::End, (at / 1000) as u32, self.trailer());
            self.schedule(at, f, None, TxKind::End);
        }
    }

    /// Gives the encoder's new rows to the packer, planning every frame
    /// they fill.
    fn take_online_rows(
        &mut self,
        now_ns: u64,
        start: Option<StartRecord>,
    ) -> Result<(), MasterError> {
        let trailer = self.trailer();
        let Some(on) = self.online.as_mut() else {
            return Ok(());
        };
        if on.packer.is_none() {
            let Some(start) = start.or_else(|| on.enc.as_ref().and_then(|e| e.start())) else {
                return Ok(());
            };
            on.packer = Some(SegmentPacker::with_trailer(&start, trailer)?);
            let start_ns = on.start_ns;
            let s = self.new_stream(&start, start_ns);
            self.stream = Some(s);
        }
        let on = self.online.as_mut().expect("online");
        let rows = core::mem::take(&mut on.rows);
        let mut packer = on.packer.take().expect("packer");
        let mut res = Ok(());
        for r in rows {
            let mut out = Vec::new();
            if let Err(e) = packer.push(&r, |f| out.push(f)) {
                res = Err(MasterError::Frame(e));
                break;
            }
            if let Some(s) = self.stream.as_mut() {
                s.unframed.push_back(r);
            }
            for f in out {
                self.online_frame(f, now_ns);
            }
        }
        self.online.as_mut().expect("online").packer = Some(packer);
        res
    }

    /// Plans an online segment frame: its deadline from the rows that end
    /// in it, as offline.
    fn online_frame(&mut self, f: FdFrame, now_ns: u64) {
        let Some(s) = self.stream.as_mut() else {
            return;
        };
        let nrows = usize::from(f.data()[3]);
        let needed = Self::at(s.start_ns, s.sched.start() as f64 * s.tick_s);
        for _ in 0..nrows {
            if let Some(r) = s.unframed.pop_front() {
                s.sched.advance(&r);
            }
        }
        let first = s.frames.is_empty();
        self.plan_segment(f, needed, now_ns);
        if first {
            self.plan_start();
            for i in 1..=u64::from(self.cfg.control_repeats) {
                self.plan_start_repeat(i * self.cfg.control_repeat_ns);
            }
        }
    }

    /// When a partly filled online frame must go out: its first row is
    /// needed within the lead time.
    fn online_flush_ns(&self) -> Option<u64> {
        let on = self.online.as_ref()?;
        let p = on.packer.as_ref()?;
        let s = self.stream.as_ref()?;
        if s.unframed.is_empty() || !p.pending() {
            return None;
        }
        let needed = Self::at(s.start_ns, s.sched.start() as f64 * s.tick_s);
        Some(needed.saturating_sub(self.cfg.lead_ns))
    }

    fn flush_online(&mut self, now_ns: u64) {
        if self.online_flush_ns().is_none_or(|t| t > now_ns) {
            return;
        }
        let Some(mut p) = self.online.as_mut().and_then(|o| o.packer.take()) else {
            return;
        };
        let mut out = Vec::new();
        // A flush of a packer that holds rows builds a valid frame.
        let _ = p.flush(|f| out.push(f));
        for f in out {
            self.online_frame(f, now_ns);
        }
        if let Some(o) = self.online.as_mut() {
            o.packer = Some(p);
        }
    }

    /// Plans every time sync due by `now_ns`, and the control refresh once
    /// it is due (on its own period, not the syncs': they grow apart).
    fn plan_syncs(&mut self, now_ns: u64) {
        while self.next_sync_ns <= now_ns {
            let t = self.next_sync_ns;
            let f = self.sync_frame(t);
            self.schedule(t, f, None, TxKind::TimeSync);
            self.sync_seq = self.sync_seq.wrapping_add(1);
            self.last_sync_ns = Some(t);
            self.sync_gap_ns = if self.sync_settling > 0 {
                self.sync_settling -= 1;
                self.cfg.sync_period_ns
            } else {
                (self.sync_gap_ns * 2).min(self.cfg.sync_period_max_ns)
            };
            self.next_sync_ns += self.sync_gap_ns;
        }
        let due = self
            .stream
            .as_ref()
            .filter(|s| s.next_refresh_ns <= now_ns)
            .map(|s| s.next_refresh_ns);
        if let Some(t) = due {
            // Clear of the syncs: a control frame queued at a sync instant
            // would delay the sync and spoil its stamp.
            let off = self.cfg.control_refresh_offset_ns;
            let near = |x: u64| x.abs_diff(t) < off;
            let at = if self.last_sync_ns.is_some_and(near) || near(self.next_sync_ns) {
                t + off
            } else {
                t
            };
            let all = all_joints(self.joints);
            let s = self.stream.as_mut().expect("stream");
            s.next_refresh_ns = t - t % self.cfg.control_refresh_ns + self.cfg.control_refresh_ns;
            let end = s.complete && t > s.last_segment_ns && s.ended != all;
            if s.started != all {
                let f = control(Command::Start, self.start_us(), self.trailer());
                self.schedule(at, f, None, TxKind::Start);
            }
            if end {
                let f = control(Command::End, (t / 1000) as u32, self.trailer());
                self.schedule(at, f, None, TxKind::End);
            }
        }
    }

    /// A time sync sent at `t`, stamped with its expected delivery instant
    /// (controller delay + frame + the joints' processing). The stamp
    /// changes the frame's stuffing, hence its length: iterated to the
    /// fixed point (two or three rounds).
    fn sync_frame(&self, t: u64) -> FdFrame {
        let link = self.cfg.link;
        let seq = self.sync_seq;
        // Timed at the length it goes out with (a secured sync is longer).
        let trailer = self.trailer();
        // Sealed as it will go out (the MAC's bits change the stuffing):
        // no other sync is sealed before this one.
        let enc = |time_ns| {
            let f = msg::encode_with(&Message::TimeSync { seq, time_ns }, trailer)
                .expect("a time sync is 8 bytes");
            self.secure
                .as_ref()
                .and_then(|s| s.peek_seal(&f).ok())
                .unwrap_or(f)
        };
        let mut f = enc(t);
        for _ in 0..4 {
            let lat =
                link.tx_delay_ns + self.frame_ns(&f) - link.phy.nominal_ns(3) + link.rx_delay_ns;
            f = enc(t + lat);
        }
        f
    }

    /// The next frame to put on the bus by `now_ns`, if one is due. Urgent
    /// frames (halts, resends) first, then planned frames by instant. A
    /// frame the bus cannot take now goes back with [`Self::requeue`].
    pub fn poll_transmit(&mut self, now_ns: u64) -> Option<Transmit> {
        self.plan_syncs(now_ns);
        self.flush_online(now_ns);
        let tx = if let Some(tx) = self.urgent.pop_front() {
            tx
        } else {
            let (&key, _) = self.plan.first_key_value()?;
            if key.0 > now_ns {
                return None;
            }
            let p = self.plan.remove(&key)?;
            Transmit {
                frame: p.frame,
                at_ns: key.0,
                deadline_ns: p.deadline_ns,
                kind: p.kind,
                key,
                prev_sent: None,
            }
        };
        let mut tx = self.mark_sent(tx);
        tx.frame = self.seal(tx.frame);
        Some(tx)
    }

    fn mark_sent(&mut self, mut tx: Transmit) -> Transmit {
        self.stats.frames_sent += 1;
        match tx.kind {
            TxKind::Segment(seq) | TxKind::Resend(seq) => {
                if let Some(s) = self.stream.as_mut() {
                    if let Some(slot) = s.sent_at.get_mut(usize::from(seq)) {
                        tx.prev_sent = *slot;
                        if slot.is_none() {
                            s.sent += 1;
                            s.first_sent[usize::from(seq)] = Some(tx.at_ns);
                        }
                        *slot = Some(tx.at_ns);
                    }
                }
                if matches!(tx.kind, TxKind::Segment(_)) {
                    self.stats.segment_frames += 1;
                } else {
                    self.stats.retransmissions += 1;
                }
            }
            TxKind::TimeSync => self.stats.time_syncs += 1,
            TxKind::Start
            | TxKind::End
            | TxKind::Halt
            | TxKind::EmergencyStop
            | TxKind::Resume
            | TxKind::Session => {
                self.stats.controls += 1;
                if let Some(s) = self.stream.as_mut() {
                    match tx.kind {
                        TxKind::Start => _ = s.start_sent_ns.get_or_insert(tx.at_ns),
                        TxKind::End => _ = s.end_sent_ns.get_or_insert(tx.at_ns),
                        _ => {}
                    }
                }
            }
        }
        tx
    }

    /// Puts back a frame from [`Self::poll_transmit`] that the bus did not
    /// take (its transmit queue was full): it is handed out again first, and
    /// counts as not sent.
    pub fn requeue(&mut self, tx: Transmit) {
        self.stats.frames_sent = self.stats.frames_sent.saturating_sub(1);
        match tx.kind {
            TxKind::Segment(seq) | TxKind::Resend(seq) => {
                if let Some(s) = self.stream.as_mut() {
                    if let Some(slot) = s.sent_at.get_mut(usize::from(seq)) {
                        if tx.prev_sent.is_none() && slot.is_some() {
                            s.sent -= 1;
                            s.first_sent[usize::from(seq)] = None;
                        }
                        *slot = tx.prev_sent;
                    }
                }
                if matches!(tx.kind, TxKind::Segment(_)) {
                    self.stats.segment_frames -= 1;
                } else {
                    self.stats.retransmissions -= 1;
                }
            }
            TxKind::TimeSync => self.stats.time_syncs -= 1,
            _ => self.stats.controls -= 1,
        }
        if tx.key == URGENT {
            self.urgent.push_front(tx);
        } else if !(self.halt.is_some() && matches!(tx.kind, TxKind::Segment(_))) {
            self.plan.insert(
                tx.key,
                Planned {
                    frame: tx.frame,
                    deadline_ns: tx.deadline_ns,
                    kind: tx.kind,
                },
            );
        }
    }

    /// Takes a frame received at `now_ns`: the joints' status frames (their
    /// acknowledgements and faults) and emergency stops. Anything else, or
    /// bytes that do not decode, is refused: counted in [`Stats`], nothing
    /// else changes.
    pub fn on_frame(&mut self, now_ns: u64, f: &FdFrame) -> Result<(), RxError> {
        if f.id() == ID_SESSION {
            self.stats.not_for_master += 1;
            return Err(RxError::NotForMaster(f.id()));
        }
        if let Some(sec) = self.secure.as_mut() {
            if let Err(e) = sec.open(f) {
                self.stats.auth_rejected += 1;
                return Err(RxError::Auth(e));
            }
        }
        let m = match msg::decode_with(f, self.trailer()) {
            Ok(m) => m,
            Err(e) => {
                self.stats.undecodable += 1;
                return Err(RxError::Decode(e));
            }
        };
        let st = match m {
            Message::Status(st) => st,
            Message::EmergencyStop { source } => {
                self.events.push_back(Event::EmergencyStop { source });
                self.begin_halt(now_ns, true);
                return Ok(());
            }
            _ => {
                self.stats.not_for_master += 1;
                return Err(RxError::NotForMaster(f.id()));
            }
        };
        if st.joint >= self.joints {
            self.stats.unknown_joint += 1;
            return Err(RxError::UnknownJoint {
                joint: st.joint,
                joints: self.joints,
            });
        }
        let j = usize::from(st.joint);
        let ack_after = self.cfg.ack_timeout_ns;
        if let Some(s) = self.stream.as_mut() {
            // The full sequence number nearest below what was sent.
            let sent = u32::from(s.sent);
            let mut full = (sent & !0xFF) | u32::from(st.next_seq);
            if full > sent {
                full = full.wrapping_sub(0x100);
            }
            // A fault is never dropped: an acknowledgement the master
            // cannot use is ignored and counted, the rest of the frame is
            // taken.
            if full > sent {
                self.stats.ack_unsent += 1;
            } else if (full as u16) < s.acked[j] {
                self.stats.acks_backwards += 1;
            } else {
                s.acked[j] = full as u16;
            }
            // `Start` and `End` acknowledged: by a status frame that left
            // the joint after it could have heard them (it arrives two
            // status periods after their first copy went out) from a joint
            // that holds this stream's first frame. A later status saying
            // otherwise (the joint restarted) brings the refreshes back.
            let settled = |sent: Option<u64>| sent.is_some_and(|t| now_ns >= t + ack_after);
            if s.acked[j] > 0 {
                let bit = 1u8 << j;
                if settled(s.start_sent_ns) {
                    s.started = if st.started {
                        s.started | bit
                    } else {
                        s.started & !bit
                    };
                }
                if settled(s.end_sent_ns) {
                    s.ended = if st.ended {
                        s.ended | bit
                    } else {
                        s.ended & !bit
                    };
                }
            }
        } else if st.next_seq != 0 {
            self.stats.ack_unsent += 1;
        }
        self.stats.status_frames += 1;
        if st.fault != self.faults[j] {
            self.faults[j] = st.fault;
            if st.fault != Fault::None {
                self.events.push_back(Event::JointFault {
                    joint: st.joint,
                    fault: st.fault,
                    at_ns: now_ns,
                });
            }
        }
        if st.fault != Fault::None && self.halt.is_none() {
            // The joint reported at once: its fault is about one frame
            // before this delivery.
            self.begin_halt(now_ns.saturating_sub(self.cfg.fault_report_ns), false);
        }
        Ok(())
    }

    /// Halts every joint along the path from `now_ns` (an operator's stop):
    /// `Halt` goes out [`MasterConfig::halt_repeats`] times and no segment
    /// frame is sent after it.
    pub fn halt(&mut self, now_ns: u64) {
        if self.halt.is_none() {
            self.begin_halt(now_ns, false);
        }
    }

    /// Emergency stop: every joint stops at once in joint space (its own
    /// emergency profile, off the path). Sent like `Halt`.
    pub fn estop(&mut self, now_ns: u64) {
        self.begin_halt(now_ns, true);
    }

    /// After a halt or emergency stop: `Resume` goes out
    /// [`MasterConfig::halt_repeats`] times, the stopped joints clear their
    /// fault and wait for a new stream, and the master takes one
    /// ([`Self::play`], [`Self::begin_online`]). Nothing happens when no
    /// stop was begun.
    pub fn resume(&mut self, now_ns: u64) {
        if self.halt.take().is_none() {
            return;
        }
        for _ in 0..self.cfg.halt_repeats {
            self.urgent.push_back(Transmit {
                frame: control(Command::Resume, (now_ns / 1000) as u32, self.trailer()),
                at_ns: now_ns,
                deadline_ns: None,
                kind: TxKind::Resume,
                key: URGENT,
                prev_sent: None,
            });
        }
        self.stream = None;
        self.online = None;
        self.faults = [Fault::None; MAX_JOINTS];
        self.plan
            .retain(|_, p| matches!(p.kind, TxKind::TimeSync | TxKind::Session));
    }

    fn begin_halt(&mut self, from_ns: u64, estop: bool) {
        if let Some(h) = self.halt.as_mut() {
            if estop && !h.estop {
                // An emergency stop overrides a halt in progress.
                h.estop = true;
                h.sent = 0;
                h.first_ns = None;
            }
            return;
        }
        self.halt = Some(Halt {
            at_us: ((from_ns / 1000) as u32).max(1),
            first_ns: None,
            sent: 0,
            estop,
            completed: estop,
        });
        // The stream is abandoned: no segment frame goes out after a halt.
        self.plan
            .retain(|_, p| !matches!(p.kind, TxKind::Segment(_)));
        self.urgent.retain(|t| !matches!(t.kind, TxKind::Resend(_)));
        self.online = None;
        if !estop {
            let s_t = self
                .stream
                .as_ref()
                .map_or(0.0, |s| (from_ns as f64 - s.start_ns as f64) * 1e-9);
            self.events.push_back(Event::Halting {
                from_ns,
                stream_time_s: s_t,
            });
        }
    }

    /// Runs the master's timers at `now_ns`: halt copies, go-back-N resends,
    /// and the events they imply. Call it after taking the frames received
    /// by `now_ns`, then drain [`Self::poll_transmit`].
    pub fn handle_timeout(&mut self, now_ns: u64) {
        self.plan_syncs(now_ns);
        let trailer = self.trailer();
        if let Some(h) = self.halt.as_mut() {
            let due = h
                .first_ns
                .map_or(now_ns, |f| f + u64::from(h.sent) * self.cfg.halt_repeat_ns);
            if h.sent < self.cfg.halt_repeats && now_ns >= due {
                h.first_ns.get_or_insert(now_ns);
                h.sent += 1;
                let (frame, kind) = if h.estop {
                    let f = msg::encode_with(
                        &Message::EmergencyStop {
                            source: self.cfg.node,
                        },
                        trailer,
                    )
                    .expect("an emergency stop is 1 byte");
                    (f, TxKind::EmergencyStop)
                } else {
                    (control(Command::Halt, h.at_us, trailer), TxKind::Halt)
                };
                self.urgent.push_back(Transmit {
                    frame,
                    at_ns: now_ns,
                    deadline_ns: None,
                    kind,
                    key: URGENT,
                    prev_sent: None,
                });
            }
            let end = f64::from(h.at_us) * 1e3 + self.cfg.path_stop.duration_s() * 1e9;
            if !h.completed && now_ns as f64 >= end {
                h.completed = true;
                let start = self.stream.as_ref().map_or(0, |s| s.start_ns);
                let s0 = (f64::from(h.at_us) * 1e3 - start as f64) * 1e-9;
                self.events.push_back(Event::StopCompleted {
                    at_ns: end as u64,
                    stream_time_s: s0 + self.cfg.path_stop.distance_s(),
                });
            }
            return;
        }
        let window = self.cfg.window;
        let timeout = self.cfg.ack_timeout_ns;
        let brake = self.brake_ns();
        let joints = usize::from(self.joints);
        let Some(s) = self.stream.as_mut() else {
            return;
        };
        let min_ack = s.acked[..joints].iter().copied().min().unwrap_or(0);
        let lo = usize::from(min_ack);
        // Go-back-N: the lowest frame some joint lacks, sent long enough
        // ago, goes out again with the frames after it.
        if let Some(Some(at)) = s.sent_at.get(lo) {
            if now_ns > at + timeout {
                let upto = (lo + usize::from(window)).min(s.frames.len());
                for seq in lo..upto {
                    if s.sent_at[seq].is_some() {
                        self.urgent.push_back(Transmit {
                            frame: s.frames[seq],
                            at_ns: now_ns,
                            deadline_ns: None,
                            kind: TxKind::Resend(seq as u16),
                            key: URGENT,
                            prev_sent: None,
                        });
                    }
                }
            }
        }
        if let Some(warn) = Self::underrun_ns(s, lo, brake, timeout) {
            let d = s.deadlines[lo];
            if now_ns >= warn && s.warned.is_none_or(|w| w < min_ack) {
                s.warned = Some(min_ack);
                self.events.push_back(Event::UnderrunForeseen {
                    seq: min_ack,
                    deadline_ns: d,
                });
            }
        }
        if s.complete && !s.played && usize::from(min_ack) == s.frames.len() {
            let end = Self::at(s.start_ns, s.sched.start() as f64 * s.tick_s);
            s.end_ns = Some(end);
            if now_ns >= end {
                s.played = true;
                self.events.push_back(Event::AllPlayed { at_ns: end });
            }
        }
    }

    /// How far ahead of playback the stream must reach for a joint not to
    /// brake: a path stop plus the margin \[ns\].
    fn brake_ns(&self) -> u64 {
        (self.cfg.path_stop.distance_s() * 1e9) as u64 + self.cfg.underrun_margin_ns
    }

    /// When the lowest unacknowledged frame `lo` counts as an underrun
    /// foreseen: the joints brake when the stream ahead covers less than a
    /// path stop (`brake`), from the start on; the master allows its
    /// acknowledgement one timeout after the frame first went out.
    fn underrun_ns(s: &Stream, lo: usize, brake: u64, timeout: u64) -> Option<u64> {
        let d = *s.deadlines.get(lo)?;
        let brakes_at = d.saturating_sub(brake).max(s.start_ns);
        let acked_by = s.first_sent[lo].map_or(0, |t| t + timeout);
        Some(brakes_at.max(acked_by))
    }

    /// The next event the controller hands out, if any.
    pub fn poll_event(&mut self) -> Option<Event> {
        self.events.pop_front()
    }

    /// When the master next needs [`Self::handle_timeout`] or
    /// [`Self::poll_transmit`] \[ns\]: the earliest planned frame, sync,
    /// halt copy, resend timer, online flush or event; 0 when a frame waits
    /// to go out now. A caller may sleep until then or until a frame
    /// arrives.
    pub fn next_event_ns(&self) -> u64 {
        let mut t = self.next_sync_ns;
        if !self.urgent.is_empty() {
            return 0;
        }
        if let Some((k, _)) = self.plan.first_key_value() {
            t = t.min(k.0);
        }
        if let Some(f) = self.online_flush_ns() {
            t = t.min(f);
        }
        if let Some(s) = &self.stream {
            t = t.min(s.next_refresh_ns);
        }
        if let Some(h) = &self.halt {
            if h.sent < self.cfg.halt_repeats {
                let due = h
                    .first_ns
                    .map_or(0, |f| f + u64::from(h.sent) * self.cfg.halt_repeat_ns);
                t = t.min(due);
            }
            return t;
        }
        if let Some(s) = &self.stream {
            let lo = s.acked[..usize::from(self.joints)]
                .iter()
                .copied()
                .min()
                .unwrap_or(0);
            if let Some(Some(at)) = s.sent_at.get(usize::from(lo)) {
                t = t.min(at + self.cfg.ack_timeout_ns + 1);
            }
            let brake = self.brake_ns();
            let warned = s.warned.is_some_and(|w| w >= lo);
            if let (false, Some(w)) = (
                warned,
                Self::underrun_ns(s, usize::from(lo), brake, self.cfg.ack_timeout_ns),
            ) {
                t = t.min(w);
            }
            if let (Some(e), false) = (s.end_ns, s.played) {
                t = t.min(e);
            }
        }
        t
    }
}

/// Bit j set for each of `joints` joints.
fn all_joints(joints: u8) -> u8 {
    if joints >= 8 {
        u8::MAX
    } else {
        (1u8 << joints) - 1
    }
}
