//! The MDLg messages and their identifiers. Layouts: `docs/wire-format.md`.
//!
//! Identifier priority (lower wins arbitration): emergency stop first, then
//! control, time sync, the segment stream, joint status.
//!
//! | id | message | direction | payload |
//! |---|---|---|---|
//! | 0x000 | [`Message::EmergencyStop`] | any → all | 1 B |
//! | 0x010 | [`Message::Control`] | master → joints | 8 B |
//! | 0x020 | [`Message::TimeSync`] | master → joints | 8 B |
//! | 0x080 | [`Message::Setup`] ([`crate::setup`]) | master → joints | 12 B descriptor, 4–64 B chunks |
//! | 0x100 | [`Message::Segments`] | master → joints | 4 B header + rows, ≤ 64 B |
//! | 0x200 + j | [`Message::Status`] | joint j → master | 12 B |
//!
//! [`decode`] is strict: wrong length, unknown identifier, unknown command or
//! fault code, a non-zero reserved bit, a row that does not parse or padding
//! that is not zero all return a [`DecodeError`]; nothing panics.

use crate::frame::{FdFrame, FrameError};
use mdlg_core::bits::{BitError, BitReader, BitWriter};
use mdlg_core::stream::{Row, Schedule, StartRecord, StreamConfig, StreamError};

/// Emergency stop identifier (highest priority).
pub const ID_ESTOP: u16 = 0x000;
/// Control identifier.
pub const ID_CONTROL: u16 = 0x010;
/// Time synchronisation identifier.
pub const ID_TIME_SYNC: u16 = 0x020;
/// Segment stream identifier.
pub const ID_SEGMENTS: u16 = 0x100;
/// Joint status identifiers: `ID_STATUS + joint` (joint 0 ..= 15).
pub const ID_STATUS: u16 = 0x200;
/// Bytes of the segment frame header.
pub const SEGMENT_HEADER: usize = 4;
/// Payload bits available to rows in one segment frame.
pub const SEGMENT_BITS: usize = (64 - SEGMENT_HEADER) * 8;
/// Bytes of an unfinished row a reader can hold.
const CARRY_BYTES: usize = mdlg_core::stream::MAX_ROW_BITS as usize / 8;

/// Decoding errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DecodeError {
    /// No message has this identifier.
    #[error("unknown identifier {0:#05x}")]
    UnknownId(u16),
    /// Wrong payload length for the message.
    #[error("identifier {id:#05x}: payload {actual} bytes, expected {expected}")]
    BadLength {
        /// Identifier.
        id: u16,
        /// Expected length (minimum, for segment frames).
        expected: usize,
        /// Actual length.
        actual: usize,
    },
    /// Unknown control command.
    #[error("unknown control command {0}")]
    BadCommand(u8),
    /// Unknown fault code.
    #[error("unknown fault code {0}")]
    BadFault(u8),
    /// Reserved bits set.
    #[error("reserved bits set")]
    Reserved,
    /// A segment frame whose rows do not parse.
    #[error("segment rows: {0}")]
    Stream(#[from] StreamError),
    /// Bits after the last row are not all zero.
    #[error("non-zero padding after the last row")]
    Padding,
    /// A segment frame out of sequence.
    #[error("segment frame {found}, expected {expected}")]
    BadSequence {
        /// Expected sequence number.
        expected: u16,
        /// Received sequence number.
        found: u16,
    },
    /// A segment frame already accepted (a repetition); harmless.
    #[error("segment frame {0} already accepted")]
    Duplicate(u16),
    /// A segment frame with rows before any start record.
    #[error("segment frame needs a stream configuration (no start record yet)")]
    NoConfig,
    /// A segment frame secured when the reader expects none, or the reverse.
    #[error("segment frame {}secured, reader expects the other", if *secured { "" } else { "not " })]
    Secured {
        /// Whether the frame says it is secured.
        secured: bool,
    },
    /// A malformed setup-transfer frame.
    #[error("setup: {0}")]
    Setup(#[from] crate::setup::SetupError),
}

/// Control commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// Start playing the stream at `at_us`.
    Start = 1,
    /// Controlled (jerk-limited) stop.
    Halt = 2,
    /// Resume after a halt.
    Resume = 3,
    /// The stream is complete: no row follows the ones sent. Running out of
    /// rows before this is an underrun. `at_us`: master time of sending.
    End = 4,
}

/// Joint fault codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// No fault.
    None = 0,
    /// Following error over its limit.
    FollowingError = 1,
    /// Velocity limit.
    Velocity = 2,
    /// Torque limit.
    Torque = 3,
    /// Position limit.
    Position = 4,
    /// A segment did not arrive in time.
    Underrun = 5,
    /// Emergency stop received.
    EmergencyStop = 6,
}

impl Fault {
    fn from_u8(v: u8) -> Option<Self> {
        Some(match v {
            0 => Self::None,
            1 => Self::FollowingError,
            2 => Self::Velocity,
            3 => Self::Torque,
            4 => Self::Position,
            5 => Self::Underrun,
            6 => Self::EmergencyStop,
            _ => return None,
        })
    }
}

/// Joint status, sent by each joint to the master.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Status {
    /// Joint index (0 ..= 15).
    pub joint: u8,
    /// Active fault.
    pub fault: Fault,
    /// Segments queued.
    pub buffer: u8,
    /// Low byte of the next segment frame sequence number the joint expects
    /// (its acknowledgement: every frame before it has been accepted).
    pub next_seq: u8,
    /// The joint holds the stream's `Start` (its instant of stream time 0):
    /// the master stops repeating `Start` once every joint says so.
    pub started: bool,
    /// The joint holds the stream's `End`: likewise for `End`.
    pub ended: bool,
    /// Position \[µrad\].
    pub position_urad: i32,
    /// Following error \[nrad\].
    pub following_error_nrad: i32,
    /// Frames the joint refused in the secured mode (authentication:
    /// forged, replayed, out of session), saturating. Carried by secured
    /// status frames only (bytes 12–13 of their 16-byte message); a plain
    /// status frame has no room and reads 0.
    pub auth_rejected: u16,
}

/// A segment frame, as a view of its payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Segments<'a> {
    /// Sequence number of this frame in the stream.
    pub seq: u16,
    /// Whether the payload starts with a start record.
    pub has_start: bool,
    /// Whether the bits after the last complete row begin a row that ends in
    /// the next frame (the frame is then full: 64 bytes, no padding).
    pub continues: bool,
    /// Rows that end in this frame (a row begun in the previous frame counts here).
    pub rows: u8,
    /// The bit stream (start record, rows, zero padding).
    pub bits: &'a [u8],
}

/// A decoded message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Message<'a> {
    /// Stop everything now. `source`: the node that raised it.
    EmergencyStop {
        /// Raising node.
        source: u8,
    },
    /// A command for all joints at a stream time.
    Control {
        /// The command.
        cmd: Command,
        /// When [µs of master time].
        at_us: u32,
    },
    /// The master's clock: its time when the frame is delivered.
    TimeSync {
        /// Sync sequence number.
        seq: u8,
        /// Master time \[ns\], 56 bits (2.28 years).
        time_ns: u64,
    },
    /// Segment rows.
    Segments(Segments<'a>),
    /// A chunk of a setup transfer (reassembled by [`crate::setup::SetupReader`]).
    Setup(crate::setup::SetupChunk<'a>),
    /// A joint's status.
    Status(Status),
}

/// The first `n` bytes of `d`: exactly `n` without a trailer; with one
/// (secured frames), at least `n` and zeros after them.
fn fixed(id: u16, d: &[u8], n: usize, trailer: usize) -> Result<&[u8], DecodeError> {
    let ok = if trailer == 0 {
        d.len() == n
    } else {
        d.len() >= n
    };
    if !ok {
        return Err(DecodeError::BadLength {
            id,
            expected: n + trailer,
            actual: d.len() + trailer,
        });
    }
    if d[n..].iter().any(|&b| b != 0) {
        return Err(DecodeError::Padding);
    }
    Ok(&d[..n])
}

/// Decodes a frame (structure only; rows are parsed by [`SegmentReader`]).
pub fn decode(f: &FdFrame) -> Result<Message<'_>, DecodeError> {
    decode_with(f, 0)
}

/// Decodes a frame whose last `trailer` bytes are not the message's: the
/// secured mode's freshness and MAC (`mdlg-secure`, checked before this),
/// or 0 for [`decode`]. A fixed-size message is then zero-padded up to the
/// trailer; a segment frame must say it is secured (header bit 2) exactly
/// when a trailer is expected.
pub fn decode_with(f: &FdFrame, trailer: usize) -> Result<Message<'_>, DecodeError> {
    let all = f.data();
    if all.len() < trailer {
        return Err(DecodeError::BadLength {
            id: f.id(),
            expected: trailer,
            actual: all.len(),
        });
    }
    let d = &all[..all.len() - trailer];
    let id = f.id();
    match id {
        ID_ESTOP => {
            let d = fixed(id, d, 1, trailer)?;
            Ok(Message::EmergencyStop { source: d[0] })
        }
        ID_CONTROL => {
            let d = fixed(id, d, 8, trailer)?;
            let cmd = match d[0] {
                1 => Command::Start,
                2 => Command::Halt,
                3 => Command::Resume,
                4 => Command::End,
                c => return Err(DecodeError::BadCommand(c)),
            };
            if d[1..4] != [0, 0, 0] {
                return Err(DecodeError::Reserved);
            }
            Ok(Message::Control {
                cmd,
                at_us: u32::from_le_bytes([d[4], d[5], d[6], d[7]]),
            })
        }
        ID_TIME_SYNC => {
            let d = fixed(id, d, 8, trailer)?;
            let mut t = [0u8; 8];
            t[..7].copy_from_slice(&d[1..8]);
            Ok(Message::TimeSync {
                seq: d[0],
                time_ns: u64::from_le_bytes(t),
            })
        }
        ID_SEGMENTS => {
            if d.len() < SEGMENT_HEADER + 1 {
                return Err(DecodeError::BadLength {
                    id,
                    expected: SEGMENT_HEADER + 1 + trailer,
                    actual: all.len(),
                });
            }
            if d[2] & !7 != 0 {
                return Err(DecodeError::Reserved);
            }
            if (d[2] & 4 != 0) != (trailer > 0) {
                return Err(DecodeError::Secured {
                    secured: d[2] & 4 != 0,
                });
            }
            Ok(Message::Segments(Segments {
                seq: u16::from_le_bytes([d[0], d[1]]),
                has_start: d[2] & 1 == 1,
                continues: d[2] & 2 == 2,
                rows: d[3],
                bits: &d[SEGMENT_HEADER..],
            }))
        }
        crate::setup::ID_SETUP => Ok(Message::Setup(crate::setup::decode_chunk_with(f, trailer)?)),
        id if (ID_STATUS..ID_STATUS + 16).contains(&id) => {
            let d = fixed(id, d, if trailer > 0 { 16 } else { 12 }, trailer)?;
            if trailer > 0 && d[14..16] != [0, 0] {
                return Err(DecodeError::Reserved);
            }
            let joint = (id - ID_STATUS) as u8;
            // Byte 0: the joint (low nibble), `started` (bit 4), `ended`
            // (bit 5); bits 6 and 7 reserved.
            if d[0] & 0x0f != joint || d[0] & 0xc0 != 0 {
                return Err(DecodeError::Reserved);
            }
            Ok(Message::Status(Status {
                joint,
                fault: Fault::from_u8(d[1]).ok_or(DecodeError::BadFault(d[1]))?,
                buffer: d[2],
                next_seq: d[3],
                started: d[0] & 0x10 != 0,
                ended: d[0] & 0x20 != 0,
                position_urad: i32::from_le_bytes([d[4], d[5], d[6], d[7]]),
                following_error_nrad: i32::from_le_bytes([d[8], d[9], d[10], d[11]]),
                auth_rejected: if trailer > 0 {
                    u16::from_le_bytes([d[12], d[13]])
                } else {
                    0
                },
            }))
        }
        id => Err(DecodeError::UnknownId(id)),
    }
}

/// Encodes a message other than [`Message::Segments`] (see [`pack_segments`]).
pub fn encode(m: &Message<'_>) -> Result<FdFrame, FrameError> {
    encode_with(m, 0)
}

/// Encodes a message with `trailer` zero bytes after it, at the end of the
/// payload (the next valid length), for the secured mode to fill
/// (`mdlg-secure`); a segment frame is marked secured when `trailer > 0`.
pub fn encode_with(m: &Message<'_>, trailer: usize) -> Result<FdFrame, FrameError> {
    if trailer == 0 {
        return encode_plain(m);
    }
    let inner = match *m {
        Message::Segments(s) => {
            let mut d = [0u8; 64];
            d[..2].copy_from_slice(&s.seq.to_le_bytes());
            d[2] = u8::from(s.has_start) | u8::from(s.continues) << 1 | 4;
            d[3] = s.rows;
            let n = s.bits.len();
            if SEGMENT_HEADER + n + trailer > 64 {
                return Err(FrameError::BadLength(SEGMENT_HEADER + n + trailer));
            }
            d[4..4 + n].copy_from_slice(s.bits);
            return with_trailer(ID_SEGMENTS, &d[..4 + n], trailer);
        }
        Message::Status(st) => {
            let plain = encode_plain(m)?;
            let mut d = [0u8; 16];
            d[..12].copy_from_slice(plain.data());
            d[12..14].copy_from_slice(&st.auth_rejected.to_le_bytes());
            return with_trailer(plain.id(), &d, trailer);
        }
        _ => encode_plain(m)?,
    };
    with_trailer(inner.id(), inner.data(), trailer)
}

/// `data`, zeros, then `trailer` zero bytes ending at a valid length.
fn with_trailer(id: u16, data: &[u8], trailer: usize) -> Result<FdFrame, FrameError> {
    let len = crate::frame::round_up_len(data.len() + trailer)
        .ok_or(FrameError::BadLength(data.len() + trailer))?;
    let mut d = [0u8; 64];
    d[..data.len()].copy_from_slice(data);
    FdFrame::new(id, &d[..len])
}

fn encode_plain(m: &Message<'_>) -> Result<FdFrame, FrameError> {
    match *m {
        Message::EmergencyStop { source } => FdFrame::new(ID_ESTOP, &[source]),
        Message::Setup(c) => crate::setup::encode_chunk(&c),
        Message::Control { cmd, at_us } => {
            let t = at_us.to_le_bytes();
            FdFrame::new(ID_CONTROL, &[cmd as u8, 0, 0, 0, t[0], t[1], t[2], t[3]])
        }
        Message::TimeSync { seq, time_ns } => {
            let t = (time_ns & ((1 << 56) - 1)).to_le_bytes();
            FdFrame::new(
                ID_TIME_SYNC,
                &[seq, t[0], t[1], t[2], t[3], t[4], t[5], t[6]],
            )
        }
        Message::Status(s) => {
            let mut d = [0u8; 12];
            d[0] = (s.joint & 15) | u8::from(s.started) << 4 | u8::from(s.ended) << 5;
            d[1] = s.fault as u8;
            d[2] = s.buffer;
            d[3] = s.next_seq;
            d[4..8].copy_from_slice(&s.position_urad.to_le_bytes());
            d[8..12].copy_from_slice(&s.following_error_nrad.to_le_bytes());
            FdFrame::new(ID_STATUS + u16::from(s.joint & 15), &d)
        }
        Message::Segments(s) => {
            let mut d = [0u8; 64];
            d[..2].copy_from_slice(&s.seq.to_le_bytes());
            d[2] = u8::from(s.has_start) | u8::from(s.continues) << 1;
            d[3] = s.rows;
            let n = s.bits.len().min(60);
            d[4..4 + n].copy_from_slice(&s.bits[..n]);
            FdFrame::padded(ID_SEGMENTS, &d[..4 + n])
        }
    }
}

/// Packs the start record (if given) and as many of `rows` as fit into one
/// segment frame with sequence number `seq`, whole rows only. Returns the
/// frame and the number of rows packed (0 if the first row is longer than a
/// frame: [`pack_stream`] splits such rows across frames).
pub fn pack_segments(
    seq: u16,
    start: Option<&StartRecord>,
    cfg: &StreamConfig,
    rows: &[Row],
) -> Result<(FdFrame, usize), FrameError> {
    let mut bits = [0u8; 60];
    let mut used = 0usize;
    {
        let mut w = BitWriter::new(&mut bits);
        if let Some(s) = start {
            s.write(&mut w).map_err(|_| FrameError::BadLength(64))?;
        }
        used = used.max(w.position());
    }
    let mut n = 0usize;
    let mut total = used;
    for r in rows.iter().take(255) {
        let l = r.bit_len(cfg) as usize;
        if total + l > SEGMENT_BITS {
            break;
        }
        total += l;
        n += 1;
    }
    let mut w = BitWriter::new(&mut bits);
    if let Some(s) = start {
        s.write(&mut w).map_err(|_| FrameError::BadLength(64))?;
    }
    for r in &rows[..n] {
        r.write(cfg, &mut w)
            .map_err(|_| FrameError::BadLength(64))?;
    }
    let bytes = w.bytes();
    let f = encode(&Message::Segments(Segments {
        seq,
        has_start: start.is_some(),
        continues: false,
        rows: n as u8,
        bits: &bits[..bytes],
    }))?;
    Ok((f, n))
}

/// How [`pack_stream_with`] sizes segment frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Packing {
    /// 64-byte frames, the last padded to the next valid length: the
    /// fewest frames.
    #[default]
    Full,
    /// The fewest payload bytes: 64-byte frames, then up to three frames
    /// of whatever valid lengths carry the rest with the least padding.
    /// More, shorter frames: each costs its header and arbitration, so the
    /// wire bits may rise while the payload falls.
    MinPayload,
}

/// Packs a whole stream (the start record, then every row) into segment
/// frames numbered from 0, handing each to `emit`; returns the frame count.
///
/// The rows form one continuous bit stream: a row that does not fit in the
/// rest of a frame starts there and ends in the next (`continues`), so every
/// frame but the last is full and no bits are spent on padding.
pub fn pack_stream(
    start: &StartRecord,
    rows: &[Row],
    emit: impl FnMut(FdFrame),
) -> Result<u16, FrameError> {
    pack_stream_with(start, rows, Packing::Full, emit)
}

/// [`pack_stream`] for the secured mode: frames that end in `trailer`
/// bytes for `mdlg-secure` to fill ([`SegmentPacker::with_trailer`]).
pub fn pack_stream_with_trailer(
    start: &StartRecord,
    rows: &[Row],
    trailer: usize,
    mut emit: impl FnMut(FdFrame),
) -> Result<u16, FrameError> {
    let mut p = SegmentPacker::with_trailer(start, trailer)?;
    for r in rows {
        p.push(r, &mut emit)?;
    }
    p.flush(&mut emit)?;
    Ok(p.next_seq())
}

/// Frame lengths of a [`Packing::MinPayload`] stream of `bits` bits whose
/// start record takes `start_bits`: `(full, tail)`, `full` 64-byte frames
/// then the non-zero lengths of `tail`, longest first.
fn min_payload_plan(bits: usize, start_bits: usize) -> (usize, [usize; 3]) {
    const LENS: [usize; 11] = [5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];
    let cap = |l: usize| (l - SEGMENT_HEADER) * 8;
    let total = bits.max(1);
    // Frames of 64 bytes carry the most per byte: all but the last three.
    let full = (total.div_ceil(SEGMENT_BITS)).saturating_sub(3);
    let rest = total - (full * SEGMENT_BITS).min(total);
    let mut best: Option<(usize, usize, [usize; 3])> = None;
    for a in LENS {
        for b in core::iter::once(0).chain(LENS.into_iter().filter(|&b| b <= a)) {
            for c in core::iter::once(0).chain(LENS.into_iter().filter(|&c| c <= b && b > 0)) {
                let frames = 1 + usize::from(b > 0) + usize::from(c > 0);
                let carry =
                    cap(a) + if b > 0 { cap(b) } else { 0 } + if c > 0 { cap(c) } else { 0 };
                // The start record must fit in frame 0.
                let first = if full > 0 { SEGMENT_BITS } else { cap(a) };
                if carry < rest || first < start_bits {
                    continue;
                }
                let payload = a + b + c;
                if best.is_none_or(|(p, f, _)| (payload, frames) < (p, f)) {
                    best = Some((payload, frames, [a, b, c]));
                }
            }
        }
    }
    (full, best.map_or([64, 64, 64], |b| b.2))
}

/// [`pack_stream`] with a choice of frame lengths.
pub fn pack_stream_with(
    start: &StartRecord,
    rows: &[Row],
    packing: Packing,
    mut emit: impl FnMut(FdFrame),
) -> Result<u16, FrameError> {
    let caps = match packing {
        Packing::Full => FrameCaps::FULL,
        Packing::MinPayload => {
            let cfg = &start.config;
            let bits = start.bit_len() as usize
                + rows.iter().map(|r| r.bit_len(cfg) as usize).sum::<usize>();
            let (full, tail) = min_payload_plan(bits, start.bit_len() as usize);
            FrameCaps {
                full,
                tail,
                trailer: 0,
            }
        }
    };
    let mut p = SegmentPacker::with_caps(start, caps)?;
    for r in rows {
        p.push(r, &mut emit)?;
    }
    p.flush(&mut emit)?;
    Ok(p.next_seq())
}

/// Payload lengths of the frames of a stream: `full` 64-byte frames, then
/// the lengths in `tail` (0: 64 again).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct FrameCaps {
    full: usize,
    tail: [usize; 3],
    /// Bytes at the end of every frame left for the secured mode.
    trailer: usize,
}

impl FrameCaps {
    const FULL: FrameCaps = FrameCaps {
        full: usize::MAX,
        tail: [64; 3],
        trailer: 0,
    };

    /// Stream bits frame `seq` carries.
    fn bits(&self, seq: u16) -> usize {
        let i = usize::from(seq);
        let len = if i < self.full {
            64
        } else {
            self.tail
                .get(i - self.full)
                .copied()
                .filter(|&l| l > 0)
                .unwrap_or(64)
        };
        (len - SEGMENT_HEADER - self.trailer) * 8
    }
}

/// Packs a stream into segment frames one row at a time, for a master that
/// gets rows as an online encoder emits them.
///
/// The rows form one continuous bit stream, as in [`pack_stream`]: a row
/// that does not fit in the rest of a frame starts there and ends in the
/// next, so [`SegmentPacker::push`] emits a frame each time one fills. The
/// frame being filled holds only whole rows (and the tail of a row begun in
/// the frame before); [`SegmentPacker::flush`] sends it early, padded, when
/// its rows are needed before it fills. Feeding every row then flushing
/// once gives exactly the frames of [`pack_stream`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SegmentPacker {
    cfg: StreamConfig,
    caps: FrameCaps,
    seq: u16,
    buf: [u8; SEGMENT_BITS / 8],
    /// Bits in `buf`.
    pos: usize,
    has_start: bool,
    /// Rows that end in the frame being filled.
    ended: u8,
}

impl SegmentPacker {
    /// A packer whose frame 0 begins with `start`.
    pub fn new(start: &StartRecord) -> Result<Self, FrameError> {
        Self::with_caps(start, FrameCaps::FULL)
    }

    /// A packer for the secured mode: every frame ends in `trailer` zero
    /// bytes for `mdlg-secure` to fill (full frames carry
    /// `64 − 4 − trailer` bytes of rows) and is marked secured.
    pub fn with_trailer(start: &StartRecord, trailer: usize) -> Result<Self, FrameError> {
        if trailer + SEGMENT_HEADER + 8 > 64 {
            return Err(FrameError::BadLength(trailer));
        }
        Self::with_caps(
            start,
            FrameCaps {
                trailer,
                ..FrameCaps::FULL
            },
        )
    }

    fn with_caps(start: &StartRecord, caps: FrameCaps) -> Result<Self, FrameError> {
        let mut buf = [0u8; SEGMENT_BITS / 8];
        let pos = {
            let mut w = BitWriter::new(&mut buf);
            start.write(&mut w).map_err(|_| FrameError::BadLength(64))?;
            w.position()
        };
        Ok(Self {
            cfg: start.config,
            caps,
            seq: 0,
            buf,
            pos,
            has_start: true,
            ended: 0,
        })
    }

    /// The sequence number of the next frame emitted.
    pub fn next_seq(&self) -> u16 {
        self.seq
    }

    /// Whether rows wait in the frame being filled (a flush would emit it).
    pub fn pending(&self) -> bool {
        self.ended > 0 || self.has_start
    }

    fn put(&mut self, b: bool) {
        if b {
            self.buf[self.pos / 8] |= 1 << (7 - self.pos % 8);
        }
        self.pos += 1;
    }

    fn emit_frame(
        &mut self,
        bytes: usize,
        continues: bool,
        emit: &mut impl FnMut(FdFrame),
    ) -> Result<(), FrameError> {
        let f = encode_with(
            &Message::Segments(Segments {
                seq: self.seq,
                has_start: self.has_start,
                continues,
                rows: self.ended,
                bits: &self.buf[..bytes],
            }),
            self.caps.trailer,
        )?;
        emit(f);
        self.seq = self.seq.wrapping_add(1);
        self.has_start = false;
        self.ended = 0;
        self.buf = [0u8; SEGMENT_BITS / 8];
        self.pos = 0;
        Ok(())
    }

    /// Appends one row, emitting every frame it fills.
    pub fn push(&mut self, row: &Row, mut emit: impl FnMut(FdFrame)) -> Result<(), FrameError> {
        let mut rb = [0u8; CARRY_BYTES];
        let mut rw = BitWriter::new(&mut rb);
        row.write(&self.cfg, &mut rw)
            .map_err(|_| FrameError::BadLength(CARRY_BYTES))?;
        let len = rw.position();
        if self.ended == u8::MAX {
            // The row count is one byte: this frame is closed.
            self.emit_frame(self.pos.div_ceil(8), false, &mut emit)?;
        }
        let mut rr = BitReader::with_bits(&rb, len);
        while rr.remaining() > self.caps.bits(self.seq).saturating_sub(self.pos) {
            // As much of the row as fits here, the rest in the next frames.
            let cap = self.caps.bits(self.seq);
            let room = cap.saturating_sub(self.pos);
            for _ in 0..room {
                let b = rr.bit().map_err(|_| FrameError::BadLength(64))?;
                self.put(b);
            }
            self.emit_frame(cap / 8, room > 0, &mut emit)?;
        }
        while rr.remaining() > 0 {
            let b = rr.bit().map_err(|_| FrameError::BadLength(64))?;
            self.put(b);
        }
        self.ended += 1;
        Ok(())
    }

    /// Emits the frame being filled, padded to the next valid length (the
    /// frame that ends a stream, or one whose rows are needed now).
    /// Nothing is emitted when it holds no row and no start record.
    pub fn flush(&mut self, mut emit: impl FnMut(FdFrame)) -> Result<(), FrameError> {
        if !self.pending() {
            return Ok(());
        }
        self.emit_frame(self.pos.div_ceil(8), false, &mut emit)
    }
}

/// Joint-side reader of segment frames: checks sequence numbers, parses the
/// start record and rows, and rejects trailing garbage.
#[derive(Debug, Clone)]
pub struct SegmentReader {
    next_seq: u16,
    cfg: Option<StreamConfig>,
    /// Which joints the next row carries.
    sched: Schedule,
    /// Head of a row begun in an earlier frame and not finished yet.
    carry: [u8; CARRY_BYTES],
    carry_bits: u16,
}

impl Default for SegmentReader {
    fn default() -> Self {
        Self {
            next_seq: 0,
            cfg: None,
            sched: Schedule::default(),
            carry: [0; CARRY_BYTES],
            carry_bits: 0,
        }
    }
}

/// A segment frame checked against a reader's state
/// ([`SegmentReader::check_into`]), not yet applied: commit it with
/// [`SegmentReader::commit`].
#[derive(Debug, Clone)]
pub struct Checked {
    seq: u16,
    cfg: StreamConfig,
    /// The schedule after the frame's rows.
    sched: Schedule,
    /// Where the head of a row continued in the next frame begins.
    tail: usize,
    continues: bool,
}

impl Checked {
    /// The stream's configuration the frame was checked with (its start
    /// record's, or the one read before).
    pub fn config(&self) -> &StreamConfig {
        &self.cfg
    }
}

/// An accepted segment frame's bits (the head of a row carried from the
/// frame before it, then its own), its start record and a cursor over its
/// rows: a joint keeps it and reads its rows later, one at a time
/// ([`Self::next_row`]), without parsing the frame again.
#[derive(Debug, Clone)]
// Word-aligned: an aligned copy is a word copy on a Cortex-M.
#[repr(align(8))]
pub struct FrameRows {
    buf: [u8; CARRY_BYTES + SEGMENT_BITS / 8],
    total: u16,
    /// The next row's first bit.
    pos: u16,
    /// Rows not read yet.
    left: u8,
    start: Option<StartRecord>,
}

impl Default for FrameRows {
    /// No rows.
    fn default() -> Self {
        Self {
            buf: [0; CARRY_BYTES + SEGMENT_BITS / 8],
            total: 0,
            pos: 0,
            left: 0,
            start: None,
        }
    }
}

/// Where a [`FrameRows`]' next row begins and how many are left: a reader
/// that parses a row and may have to take it back keeps one
/// ([`FrameRows::cursor`], [`FrameRows::rewind`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RowCursor {
    pos: u16,
    left: u8,
}

impl FrameRows {
    /// The cursor before the next row.
    pub fn cursor(&self) -> RowCursor {
        RowCursor {
            pos: self.pos,
            left: self.left,
        }
    }

    /// Back to `c`, a cursor of this frame taken before rows were read.
    pub fn rewind(&mut self, c: RowCursor) {
        self.pos = c.pos;
        self.left = c.left;
    }

    /// The frame's start record, if it has one.
    pub fn start(&self) -> Option<&StartRecord> {
        self.start.as_ref()
    }

    /// Rows not read yet.
    pub fn rows_left(&self) -> u8 {
        self.left
    }

    /// Reads the next row, which carries the joints `members` (the
    /// schedule's, as every reader of the stream keeps it); `None` after the
    /// last. The rows were checked when the frame was accepted, so a read
    /// fails only if `cfg` or `members` are not the ones it was checked with.
    pub fn next_row(
        &mut self,
        cfg: &StreamConfig,
        members: u8,
        row: &mut Row,
    ) -> Option<Result<(), StreamError>> {
        self.next_row_with(cfg, members, row, u8::MAX)
    }

    /// [`Self::next_row`] with the coefficients of the joints in `coefs`
    /// only ([`Row::read_some_into`]).
    pub fn next_row_with(
        &mut self,
        cfg: &StreamConfig,
        members: u8,
        row: &mut Row,
        coefs: u8,
    ) -> Option<Result<(), StreamError>> {
        if self.left == 0 {
            return None;
        }
        let mut r =
            BitReader::starting_at(&self.buf, usize::from(self.total), usize::from(self.pos));
        let res = Row::read_some_into(cfg, members, &mut r, row, coefs);
        self.pos = r.position() as u16;
        self.left = if res.is_ok() { self.left - 1 } else { 0 };
        Some(res)
    }
}

/// Calls `on_row` for every row of `rows` (without its coefficients) with
/// the schedule it starts from, advancing `sched`.
fn for_each_row(
    rows: &mut FrameRows,
    cfg: &StreamConfig,
    sched: &mut Schedule,
    row: &mut Row,
    mut on_row: impl FnMut(&StreamConfig, &Row),
) -> Result<(), StreamError> {
    // Only the rows' syntax and spans: the coefficients are checked and
    // skipped, not decoded.
    while let Some(res) = rows.next_row_with(cfg, sched.members(), row, 0) {
        res?;
        sched.advance(row);
        on_row(cfg, row);
    }
    Ok(())
}

impl SegmentReader {
    /// A reader expecting frame 0.
    pub fn new() -> Self {
        Self::default()
    }

    /// Back to [`Self::new`]'s state, in place (the carried bytes are read
    /// only as far as their count, which is cleared: a joint starting a
    /// stream spares the copy of a fresh reader).
    pub fn reset(&mut self) {
        self.next_seq = 0;
        self.cfg = None;
        self.sched = Schedule::default();
        self.carry_bits = 0;
    }

    /// The stream configuration, once a start record was read.
    pub fn config(&self) -> Option<&StreamConfig> {
        self.cfg.as_ref()
    }

    /// Which joints the next row carries, and when each joint's last segment ends.
    pub fn schedule(&self) -> &Schedule {
        &self.sched
    }

    /// The sequence number of the next frame this reader accepts: every
    /// frame before it has been accepted (the joint's acknowledgement).
    pub fn next_seq(&self) -> u16 {
        self.next_seq
    }

    /// Checks one segment frame against the reader's state in one pass over
    /// its bits, reading its rows into `scratch` (a joint keeps one: a row
    /// is about 1 kB) and calling `on_row` with the stream's configuration
    /// (this frame's start record's, or the one read before) for each as it
    /// is read (every field but the blocks' coefficients `z`, which are
    /// checked and skipped: read them later with [`FrameRows::next_row`]); the
    /// frame's bits go to `out` (valid on `Ok` only: a joint checks into a
    /// free slot of its queue of frames, with no copy). The reader does not
    /// change. On error, `on_row` may have seen the rows before the bad
    /// one: a caller that acts on them waits for the `Ok`.
    pub fn check_into(
        &self,
        s: &Segments<'_>,
        scratch: &mut Row,
        out: &mut FrameRows,
        on_row: impl FnMut(&StreamConfig, &Row),
    ) -> Result<Checked, DecodeError> {
        self.check_as(false, s, scratch, out, on_row)
    }

    /// [`Self::check_into`], or with `new` as a new reader ([`Self::new`])
    /// would check the frame, whatever this one holds: a joint checks the
    /// frame 0 of a new stream so before it drops the old one (commit it
    /// after [`Self::reset`]).
    pub fn check_as(
        &self,
        new: bool,
        s: &Segments<'_>,
        scratch: &mut Row,
        out: &mut FrameRows,
        on_row: impl FnMut(&StreamConfig, &Row),
    ) -> Result<Checked, DecodeError> {
        let (next_seq, carry_bits, held) = if new {
            (0, 0, None)
        } else {
            (self.next_seq, usize::from(self.carry_bits), self.cfg)
        };
        // A frame from the last 2^15 already accepted is a repetition: it is
        // ignored (retransmission and redundancy make them normal).
        let behind = next_seq.wrapping_sub(s.seq);
        if behind != 0 && behind < 0x8000 {
            return Err(DecodeError::Duplicate(s.seq));
        }
        if s.seq != next_seq {
            return Err(DecodeError::BadSequence {
                expected: next_seq,
                found: s.seq,
            });
        }
        if s.has_start && carry_bits > 0 {
            return Err(DecodeError::Reserved);
        }
        // The carried head of a row, then this frame's bits: byte copies,
        // since the carry ends on a byte boundary (`commit`); the bits
        // before it in its first byte are not read.
        let cb = carry_bits.div_ceil(8);
        let end = cb + s.bits.len();
        if end > out.buf.len() {
            return Err(StreamError::from(BitError::BufferFull).into());
        }
        out.buf[..cb].copy_from_slice(&self.carry[..cb]);
        out.buf[cb..end].copy_from_slice(s.bits);
        let total = end * 8;
        let mut r = BitReader::starting_at(&out.buf, total, cb * 8 - carry_bits);
        // Read in place and used by reference: a start record is 160 bytes,
        // a schedule 72, and each copy costs a drive a pass over them.
        out.start = None;
        if s.has_start {
            out.start = Some(StartRecord::read(&mut r)?);
        }
        let cfg = match (&out.start, held) {
            (Some(st), _) => st.config,
            (None, Some(c)) => c,
            (None, None) => return Err(DecodeError::NoConfig),
        };
        let mut checked = Checked {
            seq: s.seq,
            cfg,
            sched: match &out.start {
                Some(st) => Schedule::new(st.config.joints),
                None if new => Schedule::default(),
                None => self.sched,
            },
            tail: 0,
            continues: s.continues,
        };
        out.total = total as u16;
        out.pos = r.position() as u16;
        out.left = s.rows;
        let rows_at = out.pos;
        for_each_row(out, &cfg, &mut checked.sched, scratch, on_row)?;
        let tail = usize::from(out.pos);
        let mut r = BitReader::starting_at(&out.buf, total, tail);
        if s.continues {
            // The rest begins the next row: at least one bit, at most a row.
            let left = total - tail;
            if left == 0 || left > mdlg_core::stream::MAX_ROW_BITS as usize {
                return Err(DecodeError::Reserved);
            }
        } else {
            while r.remaining() > 0 {
                let n = r.remaining().min(64) as u32;
                if r.bits(n).map_err(StreamError::from)? != 0 {
                    return Err(DecodeError::Padding);
                }
            }
        }
        out.pos = rows_at;
        out.left = s.rows;
        checked.tail = tail;
        Ok(checked)
    }

    /// Applies a frame [`Self::check_into`] accepted (`rows`: the frame
    /// bits it wrote): the reader expects the next frame. A `Checked` from
    /// another state of this reader (a frame checked before another was
    /// committed) is refused.
    pub fn commit(&mut self, c: &Checked, rows: &FrameRows) -> Result<(), DecodeError> {
        if c.seq != self.next_seq {
            return Err(DecodeError::BadSequence {
                expected: self.next_seq,
                found: c.seq,
            });
        }
        // Into place, ending on a byte boundary (the next frame's bits then
        // follow it with a byte copy), once it is sure to fit: a refused
        // commit changes nothing.
        let total = usize::from(rows.total);
        if c.continues && (c.tail > total || total - c.tail > CARRY_BYTES * 8) {
            return Err(DecodeError::Reserved);
        }
        self.carry_bits = 0;
        if c.continues {
            // A checked frame ends on a byte boundary (`check_as` lays it
            // out so): its last bytes are the carry, bit for bit.
            let bits = total - c.tail;
            let (cb, end) = (bits.div_ceil(8), total / 8);
            self.carry[..cb].copy_from_slice(&rows.buf[end - cb..end]);
            self.carry_bits = bits as u16;
        }
        self.cfg = Some(c.cfg);
        self.sched = c.sched;
        self.next_seq = self.next_seq.wrapping_add(1);
        Ok(())
    }

    /// Checks one segment frame as [`Self::read`] would and calls `on_row`
    /// for each of its rows, without changing the reader (a joint counts
    /// its own segments before it commits queue space). On error `on_row`
    /// sees no row.
    pub fn peek(&self, s: &Segments<'_>, mut on_row: impl FnMut(&Row)) -> Result<(), DecodeError> {
        let mut rows = FrameRows::default();
        let c = self.check_into(s, &mut Row::default(), &mut rows, |_, _| {})?;
        // Checked: the reads succeed; whole rows this time.
        let mut sched = match rows.start {
            Some(st) => Schedule::new(st.config.joints),
            None => self.sched,
        };
        loop {
            // A fresh row each, as `read` hands them out.
            let mut row = Row::default();
            match rows.next_row(&c.cfg, sched.members(), &mut row) {
                Some(Ok(())) => {
                    sched.advance(&row);
                    on_row(&row);
                }
                _ => break,
            }
        }
        Ok(())
    }

    /// Parses one segment frame, calling `on_start` for its start record and
    /// `on_row` for each row, in order. On error nothing of the frame is
    /// delivered and the reader's state is unchanged (rows accepted from
    /// earlier frames stay accepted).
    pub fn read(
        &mut self,
        s: &Segments<'_>,
        mut on_start: impl FnMut(&StartRecord),
        on_row: impl FnMut(&Row),
    ) -> Result<(), DecodeError> {
        let mut rows = FrameRows::default();
        let c = self.check_into(s, &mut Row::default(), &mut rows, |_, _| {})?;
        let cfg = c.cfg;
        let mut sched = match rows.start {
            Some(st) => Schedule::new(st.config.joints),
            None => self.sched,
        };
        self.commit(&c, &rows)?;
        if let Some(st) = rows.start {
            on_start(&st);
        }
        // Checked above: these reads succeed. A fresh row each (the
        // entries of non-members as `Row::read` leaves them).
        let mut on_row = on_row;
        loop {
            let mut row = Row::default();
            match rows.next_row(&cfg, sched.members(), &mut row) {
                Some(Ok(())) => {
                    sched.advance(&row);
                    on_row(&row);
                }
                _ => break,
            }
        }
        Ok(())
    }
}
