//! A C ABI over the MDLg joint interpreter ([`joint_sim::Interpreter`]),
//! for drive firmware written in C. `include/mdlg.h` is generated from this
//! file by cbindgen (`cbindgen.toml`; CI checks that it has not drifted).
//!
//! - **Caller-owned state.** A joint is an [`MdlgJoint`]: opaque bytes of
//!   [`MDLG_JOINT_SIZE`] at an alignment of [`MDLG_JOINT_ALIGN`] that the
//!   caller places (static, stack or a pool); nothing is allocated.
//! - **Status codes.** Every call returns an [`MdlgStatus`];
//!   [`mdlg_strerror`] names it. A refused frame leaves everything accepted
//!   before it in place.
//! - **No unwinding.** Nothing here panics on any input (the interpreter
//!   refuses bad frames with typed errors); a C image links the
//!   `panic-handler` feature, which aborts, and `extern "C"` functions abort
//!   rather than unwind in any case.
//! - **Time is passed in.** `now_ns` is the drive's local clock
//!   (monotonic, ns); the interpreter keeps its own model of the master's.
//!
//! Costs, interrupt and thread safety are stated per call. One joint's
//! calls must not run concurrently with each other (one owner, e.g. the
//! servo task, or a lock); different joints are independent.
//!
//! The calls as C makes them (here from Rust; `tests/c/test_mdlg.c` plays a
//! whole recorded stream through them in C):
//!
//! ```
//! use mdlg_ffi::*;
//! let mut joint = MdlgJoint { _opaque: [0; MDLG_JOINT_WORDS] };
//! let mut cfg = core::mem::MaybeUninit::<MdlgConfig>::uninit();
//! let mut tick = core::mem::MaybeUninit::<MdlgTick>::uninit();
//! // SAFETY: every pointer is to a live, exclusively borrowed local.
//! unsafe {
//!     assert_eq!(mdlg_config_default(cfg.as_mut_ptr()), MdlgStatus::Ok);
//!     assert_eq!(mdlg_joint_init(&mut joint, cfg.as_ptr()), MdlgStatus::Ok);
//!     // A time sync (id 0x020): master time 1 ms at local time 1 ms.
//!     let sync = [0u8, 0x40, 0x42, 0x0F, 0, 0, 0, 0];
//!     assert_eq!(mdlg_joint_on_frame(&mut joint, 0x020, sync.as_ptr(), 8, 1_000_000), MdlgStatus::Ok);
//!     // A frame that is no protocol message changes nothing.
//!     assert_eq!(mdlg_joint_on_frame(&mut joint, 0x7F0, sync.as_ptr(), 8, 1_000_000), MdlgStatus::Decode);
//!     assert_eq!(mdlg_joint_tick(&mut joint, 2_000_000, core::ptr::null(), tick.as_mut_ptr()), MdlgStatus::Ok);
//!     assert_eq!(tick.assume_init().mode, MdlgMode::Idle);
//! }
//! ```
#![cfg_attr(not(test), no_std)]

use core::ffi::c_char;
use joint_sim::interp::{Config, Feedback, Interpreter, Limits, Mode, RxError};
use joint_sim::stop::StopLimits;
use mdlg_wire::msg::Fault;
use mdlg_wire::FdFrame;

/// Segment queue capacity of a joint (segments received ahead of play).
pub const MDLG_QUEUE: usize = 16;

/// 64-bit words of an [`MdlgJoint`].
pub const MDLG_JOINT_WORDS: usize = 1478;

/// Bytes of an [`MdlgJoint`] (the interpreter and its queue; checked at
/// compile time on every target).
pub const MDLG_JOINT_SIZE: usize = MDLG_JOINT_WORDS * 8;

/// Alignment of an [`MdlgJoint`] \[bytes\].
pub const MDLG_JOINT_ALIGN: usize = 8;

/// Largest CAN-FD payload \[bytes\].
pub const MDLG_FRAME_MAX: usize = 64;

/// A joint's state, owned by the caller: [`MDLG_JOINT_SIZE`] bytes aligned
/// to [`MDLG_JOINT_ALIGN`]. Initialise it with [`mdlg_joint_init`] before
/// any other call; copying it is allowed only between calls.
///
/// (Its words are `u64` so that C gives it the same alignment.)
#[repr(C)]
pub struct MdlgJoint {
    /// The state's bytes: opaque, touched only by these calls.
    pub _opaque: [u64; MDLG_JOINT_WORDS],
}

/// What lives in an [`MdlgJoint`]'s bytes.
#[repr(C)]
struct State {
    /// [`MAGIC`] once initialised.
    magic: u32,
    interp: Interpreter<MDLG_QUEUE>,
    /// The status frame the last tick made due, until taken.
    status: Option<FdFrame>,
}

const MAGIC: u32 = 0x4D44_4C47; // "MDLG"

const _: () = assert!(core::mem::size_of::<State>() <= MDLG_JOINT_SIZE);

const _: () = assert!(core::mem::align_of::<State>() <= MDLG_JOINT_ALIGN);
const _: () = assert!(core::mem::align_of::<MdlgJoint>() >= MDLG_JOINT_ALIGN);
const _: () = assert!(core::mem::size_of::<MdlgJoint>() == MDLG_JOINT_SIZE);

/// Result of every call.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MdlgStatus {
    /// Done.
    Ok = 0,
    /// A pointer argument was NULL.
    Null = 1,
    /// The joint's storage is not aligned to [`MDLG_JOINT_ALIGN`].
    Misaligned = 2,
    /// The joint was not initialised with [`mdlg_joint_init`].
    Uninit = 3,
    /// A configuration value is out of range (not finite, negative, or a
    /// position range that is empty).
    BadConfig = 4,
    /// A frame longer than 64 bytes, of a length CAN-FD cannot carry, or
    /// with an identifier beyond 11 bits.
    BadFrame = 5,
    /// A frame that does not decode (unknown identifier, truncated,
    /// corrupt, a bad field); nothing changed.
    Decode = 6,
    /// The segment queue cannot take the frame's segments now; nothing
    /// changed. The master resends it.
    QueueFull = 7,
    /// The stream has no segments for this joint's index.
    NoSuchJoint = 8,
    /// A new stream (or new learned atoms) while one is playing.
    Busy = 9,
    /// A setup transfer out of order, too long or failing its CRC.
    Setup = 10,
    /// A learned-atoms transfer whose bytes do not parse.
    Atoms = 11,
    /// No status frame is due ([`mdlg_joint_status_frame`]).
    NoStatus = 12,
    /// A fault code outside [`MdlgFault`].
    BadFault = 13,
    /// Secured mode ([`mdlg_joint_secure`]): the frame failed
    /// authentication (forged, replayed, of another session, unsecured) and
    /// was not parsed; counted in the status frame.
    Auth = 14,
}

/// What the joint is doing.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MdlgMode {
    /// No stream: holding the last reference.
    Idle = 0,
    /// A stream is loaded; holding its start until `Start`.
    Ready = 1,
    /// Playing the stream.
    Playing = 2,
    /// The stream ended and was played out: holding.
    Finished = 3,
    /// A controlled stop in progress.
    Stopping = 4,
    /// Stopped after a fault or halt, holding; the master's `Resume` clears.
    Stopped = 5,
}

/// Fault codes (those of the status frame).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MdlgFault {
    /// No fault.
    None = 0,
    /// Following error over its limit.
    FollowingError = 1,
    /// Velocity over its limit.
    Velocity = 2,
    /// Torque over its limit.
    Torque = 3,
    /// Position outside its range.
    Position = 4,
    /// A segment did not arrive in time.
    Underrun = 5,
    /// Emergency stop.
    EmergencyStop = 6,
}

/// Joint settings ([`mdlg_config_default`] fills the defaults).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MdlgConfig {
    /// This joint's index in the stream (0-based).
    pub joint: u8,
    /// Largest |reference − measured position| \[rad\].
    pub following_error: f64,
    /// Largest |measured velocity| \[rad/s\].
    pub velocity: f64,
    /// Largest |measured torque| \[N·m\] (`INFINITY`: unlimited).
    pub torque: f64,
    /// Position range \[rad\] (`-INFINITY`, `INFINITY`: unlimited).
    pub position_min: f64,
    /// Upper end of the position range \[rad\].
    pub position_max: f64,
    /// Controlled stop: acceleration \[rad/s²\] and jerk \[rad/s³\].
    pub stop_accel: f64,
    /// Jerk of the controlled stop \[rad/s³\].
    pub stop_jerk: f64,
    /// Emergency stop: acceleration \[rad/s²\].
    pub estop_accel: f64,
    /// Jerk of the emergency stop \[rad/s³\].
    pub estop_jerk: f64,
    /// Path stop: braking of stream time \[1/s²\].
    pub path_accel: f64,
    /// Jerk of the path stop \[1/s³\].
    pub path_jerk: f64,
    /// Status frame period \[µs\]; 0 disables status frames.
    pub status_period_us: u32,
}

/// Drive feedback for one tick.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MdlgFeedback {
    /// Measured position \[rad\].
    pub position: f64,
    /// Measured velocity \[rad/s\].
    pub velocity: f64,
    /// Measured torque \[N·m\].
    pub torque: f64,
}

/// One tick's output: the reference the position loop follows.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MdlgTick {
    /// Reference position \[rad\].
    pub position: f64,
    /// Reference velocity \[rad/s\] (feed-forward).
    pub velocity: f64,
    /// Reference acceleration \[rad/s²\] (feed-forward).
    pub acceleration: f64,
    /// Mode after the tick.
    pub mode: MdlgMode,
    /// Active fault.
    pub fault: MdlgFault,
    /// A status frame is due: take it with [`mdlg_joint_status_frame`].
    pub status_due: bool,
}

/// A CAN-FD frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MdlgFrame {
    /// 11-bit identifier.
    pub id: u32,
    /// Payload bytes used.
    pub len: u8,
    /// Payload.
    pub data: [u8; MDLG_FRAME_MAX],
}

fn config_of(c: &MdlgConfig) -> Option<Config> {
    let finite_pos = |v: f64| v.is_finite() && v > 0.0;
    let limit = |v: f64| !v.is_nan() && v > 0.0;
    let ok = limit(c.following_error)
        && limit(c.velocity)
        && limit(c.torque)
        && !c.position_min.is_nan()
        && !c.position_max.is_nan()
        && c.position_min <= c.position_max
        && [
            c.stop_accel,
            c.stop_jerk,
            c.estop_accel,
            c.estop_jerk,
            c.path_accel,
            c.path_jerk,
        ]
        .iter()
        .all(|&v| finite_pos(v));
    ok.then_some(Config {
        joint: c.joint,
        limits: Limits {
            following_error: c.following_error,
            velocity: c.velocity,
            torque: c.torque,
            position: (c.position_min, c.position_max),
        },
        stop: StopLimits {
            accel: c.stop_accel,
            jerk: c.stop_jerk,
        },
        estop: StopLimits {
            accel: c.estop_accel,
            jerk: c.estop_jerk,
        },
        path_stop: StopLimits {
            accel: c.path_accel,
            jerk: c.path_jerk,
        },
        status_period_us: c.status_period_us,
    })
}

fn default_config() -> MdlgConfig {
    let d = Config::default();
    MdlgConfig {
        joint: d.joint,
        following_error: d.limits.following_error,
        velocity: d.limits.velocity,
        torque: d.limits.torque,
        position_min: d.limits.position.0,
        position_max: d.limits.position.1,
        stop_accel: d.stop.accel,
        stop_jerk: d.stop.jerk,
        estop_accel: d.estop.accel,
        estop_jerk: d.estop.jerk,
        path_accel: d.path_stop.accel,
        path_jerk: d.path_stop.jerk,
        status_period_us: d.status_period_us,
    }
}

fn mode_of(m: Mode) -> MdlgMode {
    match m {
        Mode::Idle => MdlgMode::Idle,
        Mode::Ready => MdlgMode::Ready,
        Mode::Playing => MdlgMode::Playing,
        Mode::Finished => MdlgMode::Finished,
        Mode::Stopping => MdlgMode::Stopping,
        Mode::Stopped => MdlgMode::Stopped,
    }
}

fn fault_of(f: Fault) -> MdlgFault {
    match f {
        Fault::None => MdlgFault::None,
        Fault::FollowingError => MdlgFault::FollowingError,
        Fault::Velocity => MdlgFault::Velocity,
        Fault::Torque => MdlgFault::Torque,
        Fault::Position => MdlgFault::Position,
        Fault::Underrun => MdlgFault::Underrun,
        Fault::EmergencyStop => MdlgFault::EmergencyStop,
    }
}

fn fault_from(code: u32) -> Option<Fault> {
    Some(match code {
        0 => Fault::None,
        1 => Fault::FollowingError,
        2 => Fault::Velocity,
        3 => Fault::Torque,
        4 => Fault::Position,
        5 => Fault::Underrun,
        6 => Fault::EmergencyStop,
        _ => return None,
    })
}

fn status_of(e: RxError) -> MdlgStatus {
    match e {
        RxError::Decode(_) => MdlgStatus::Decode,
        RxError::QueueFull { .. } => MdlgStatus::QueueFull,
        RxError::NoSuchJoint { .. } => MdlgStatus::NoSuchJoint,
        RxError::Busy => MdlgStatus::Busy,
        RxError::Setup(_) => MdlgStatus::Setup,
        RxError::Atoms(_) => MdlgStatus::Atoms,
        RxError::Auth(_) => MdlgStatus::Auth,
        _ => MdlgStatus::Decode,
    }
}

/// The initialised state behind `j`.
///
/// # Safety
/// `j` is NULL or points to an [`MdlgJoint`] the caller owns and does not
/// touch during the call.
unsafe fn state<'a>(j: *mut MdlgJoint) -> Result<&'a mut State, MdlgStatus> {
    if j.is_null() {
        return Err(MdlgStatus::Null);
    }
    if (j as usize) % MDLG_JOINT_ALIGN != 0 {
        return Err(MdlgStatus::Misaligned);
    }
    // SAFETY: `j` is non-null, aligned for `State` (checked above and by the
    // compile-time asserts) and points to MDLG_JOINT_SIZE ≥ size_of::<State>()
    // bytes the caller owns; `magic` is the first field of the `repr(C)`
    // `State`, and any bit pattern is a valid `u32`.
    let magic = unsafe { core::ptr::read(j.cast::<u32>()) };
    if magic != MAGIC {
        return Err(MdlgStatus::Uninit);
    }
    // SAFETY: `magic` is only ever MAGIC after `mdlg_joint_init` wrote a
    // whole valid `State` there; the caller gives exclusive access for the
    // call (the documented contract), so no other reference exists.
    Ok(unsafe { &mut *j.cast::<State>() })
}

/// Fills `out` with the default joint settings (joint 0, following error
/// 0.05 rad, velocity 5 rad/s, unlimited torque and position, stop 5 rad/s²
/// and 100 rad/s³, emergency stop 20 rad/s² and 1000 rad/s³, path stop 5
/// and 100, status every 10 ms).
///
/// Cost: a copy. Any context.
///
/// # Safety
/// `out` is NULL or points to writable memory for an [`MdlgConfig`].
#[no_mangle]
pub unsafe extern "C" fn mdlg_config_default(out: *mut MdlgConfig) -> MdlgStatus {
    if out.is_null() {
        return MdlgStatus::Null;
    }
    // SAFETY: non-null, and the caller provides a writable MdlgConfig.
    unsafe { out.write(default_config()) };
    MdlgStatus::Ok
}

/// Initialises (or re-initialises: everything is forgotten) the joint at
/// `j` with the settings `cfg`.
///
/// Cost: writes the whole state (about [`MDLG_JOINT_SIZE`] bytes). Not in
/// an interrupt that may preempt another call on the same joint.
///
/// # Safety
/// `j` is NULL or points to [`MDLG_JOINT_SIZE`] writable bytes the caller
/// owns; `cfg` is NULL or points to a readable [`MdlgConfig`].
#[no_mangle]
pub unsafe extern "C" fn mdlg_joint_init(j: *mut MdlgJoint, cfg: *const MdlgConfig) -> MdlgStatus {
    if j.is_null() || cfg.is_null() {
        return MdlgStatus::Null;
    }
    if (j as usize) % MDLG_JOINT_ALIGN != 0 {
        return MdlgStatus::Misaligned;
    }
    // SAFETY: non-null, and the caller provides a readable MdlgConfig.
    let c = unsafe { cfg.read() };
    let Some(config) = config_of(&c) else {
        return MdlgStatus::BadConfig;
    };
    let s = State {
        magic: MAGIC,
        interp: Interpreter::new(config),
        status: None,
    };
    // SAFETY: `j` is non-null and aligned (checked), and points to
    // MDLG_JOINT_SIZE ≥ size_of::<State>() writable bytes the caller owns;
    // `write` does not read or drop what was there.
    unsafe { j.cast::<State>().write(s) };
    MdlgStatus::Ok
}

/// Hands the joint one received CAN-FD frame (identifier `id`, `len`
/// payload bytes at `data`) at local time `now_ns`. Frames not meant for
/// the joints' protocol return [`MdlgStatus::Decode`] and change nothing;
/// so does every refused frame.
///
/// Cost: a control frame about 480 instructions on a Cortex-M4F, a time
/// sync up to about 5,700 (the clock fit over its 16 samples); a segment
/// frame is checked whole (every row's syntax and spans, integers only,
/// coefficients skipped: about 6,700 for a full 64-byte frame with the
/// start record) and kept, its rows decoded later by [`mdlg_joint_tick`];
/// see the README for measured counts. May run in the
/// CAN receive interrupt if no other call on this joint can preempt it or
/// be preempted by it.
///
/// # Safety
/// `j` is NULL or an initialised joint; `data` is NULL (with `len` 0) or
/// points to `len` readable bytes.
#[no_mangle]
pub unsafe extern "C" fn mdlg_joint_on_frame(
    j: *mut MdlgJoint,
    id: u32,
    data: *const u8,
    len: usize,
    now_ns: u64,
) -> MdlgStatus {
    // SAFETY: forwarded contract of this function.
    let s = match unsafe { state(j) } {
        Ok(s) => s,
        Err(e) => return e,
    };
    if len > MDLG_FRAME_MAX || id > 0x7FF || (data.is_null() && len > 0) {
        return if data.is_null() {
            MdlgStatus::Null
        } else {
            MdlgStatus::BadFrame
        };
    }
    let bytes: &[u8] = if len == 0 {
        &[]
    } else {
        // SAFETY: non-null with `len` ≤ 64 readable bytes (the contract).
        unsafe { core::slice::from_raw_parts(data, len) }
    };
    // Filled in place (a frame returned by value is one more copy of 68
    // bytes per received frame).
    let mut frame = FdFrame::EMPTY;
    if frame.set(id as u16, bytes).is_err() {
        return MdlgStatus::BadFrame;
    }
    match s.interp.on_frame(&frame, now_ns) {
        Ok(()) => MdlgStatus::Ok,
        Err(e) => status_of(e),
    }
}

/// One servo tick at local time `now_ns` with the drive's feedback `fb`
/// (NULL: none, the predicates are skipped): the reference to follow,
/// written to `out`. Call it at the servo rate.
///
/// Cost: evaluates one segment (typical: about 1,500 instructions on a
/// Cortex-M4F) and, while accepted frames have rows left, does half a row's
/// decode: its parse in one tick, this joint's segment in the next (up to
/// about 5,700 per tick for a six-joint row); at a segment hand-off it
/// takes the next from the queue (decoding a row at once only if none is
/// ready). See the README for measured instruction counts. Meant for the
/// servo interrupt or task.
///
/// # Safety
/// `j` is NULL or an initialised joint; `fb` is NULL or readable; `out` is
/// NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn mdlg_joint_tick(
    j: *mut MdlgJoint,
    now_ns: u64,
    fb: *const MdlgFeedback,
    out: *mut MdlgTick,
) -> MdlgStatus {
    // SAFETY: forwarded contract of this function.
    let s = match unsafe { state(j) } {
        Ok(s) => s,
        Err(e) => return e,
    };
    if out.is_null() {
        return MdlgStatus::Null;
    }
    let feedback = if fb.is_null() {
        None
    } else {
        // SAFETY: non-null and readable (the contract).
        let f = unsafe { fb.read() };
        Some(Feedback {
            position: f.position,
            velocity: f.velocity,
            torque: f.torque,
        })
    };
    let t = s.interp.tick(now_ns, feedback);
    if t.status.is_some() {
        s.status = t.status;
    }
    let tick = MdlgTick {
        position: t.reference.p,
        velocity: t.reference.v,
        acceleration: t.reference.a,
        mode: mode_of(t.mode),
        fault: fault_of(t.fault),
        status_due: s.status.is_some(),
    };
    // SAFETY: non-null and writable (the contract).
    unsafe { out.write(tick) };
    MdlgStatus::Ok
}

/// Takes the status frame the last tick made due into `out` (the joint's
/// acknowledgement, mode and fault, for the master), or returns
/// [`MdlgStatus::NoStatus`].
///
/// Cost: a copy. Same context as [`mdlg_joint_tick`].
///
/// # Safety
/// `j` is NULL or an initialised joint; `out` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn mdlg_joint_status_frame(
    j: *mut MdlgJoint,
    out: *mut MdlgFrame,
) -> MdlgStatus {
    // SAFETY: forwarded contract of this function.
    let s = match unsafe { state(j) } {
        Ok(s) => s,
        Err(e) => return e,
    };
    if out.is_null() {
        return MdlgStatus::Null;
    }
    let Some(f) = s.status.take() else {
        return MdlgStatus::NoStatus;
    };
    let mut data = [0u8; MDLG_FRAME_MAX];
    data[..f.data().len()].copy_from_slice(f.data());
    let frame = MdlgFrame {
        id: u32::from(f.id()),
        len: f.data().len() as u8,
        data,
    };
    // SAFETY: non-null and writable (the contract).
    unsafe { out.write(frame) };
    MdlgStatus::Ok
}

/// A stop the drive asks for itself at local time `now_ns` (its halt
/// input): along the path while playing, like the master's `Halt`; no
/// fault is reported.
///
/// Cost: plans the stop (a few hundred instructions). Same context as
/// [`mdlg_joint_tick`].
///
/// # Safety
/// `j` is NULL or an initialised joint.
#[no_mangle]
pub unsafe extern "C" fn mdlg_joint_halt(j: *mut MdlgJoint, now_ns: u64) -> MdlgStatus {
    // SAFETY: forwarded contract of this function.
    match unsafe { state(j) } {
        Ok(s) => {
            s.interp.halt(now_ns);
            MdlgStatus::Ok
        }
        Err(e) => e,
    }
}

/// A fault the drive detected itself (`fault`: an [`MdlgFault`] code) at
/// local time `now_ns`: the joint stops as for its own predicates and
/// reports the fault in its next status frame.
///
/// Cost and context as [`mdlg_joint_halt`].
///
/// # Safety
/// `j` is NULL or an initialised joint.
#[no_mangle]
pub unsafe extern "C" fn mdlg_joint_raise(
    j: *mut MdlgJoint,
    fault: u32,
    now_ns: u64,
) -> MdlgStatus {
    // SAFETY: forwarded contract of this function.
    let s = match unsafe { state(j) } {
        Ok(s) => s,
        Err(e) => return e,
    };
    let Some(f) = fault_from(fault) else {
        return MdlgStatus::BadFault;
    };
    s.interp.raise(f, now_ns);
    MdlgStatus::Ok
}

/// Segments queued ahead of play, or -1 if `j` is not an initialised joint.
///
/// Cost: a read. Any context that may call [`mdlg_joint_tick`].
///
/// # Safety
/// `j` is NULL or an initialised joint.
#[no_mangle]
pub unsafe extern "C" fn mdlg_joint_queued(j: *mut MdlgJoint) -> i32 {
    // SAFETY: forwarded contract of this function.
    match unsafe { state(j) } {
        Ok(s) => s.interp.queued() as i32,
        Err(_) => -1,
    }
}

/// Turns the secured mode on (`mdlg_secure`, `docs/security.md`): from now
/// on the joint takes only frames sealed in the session the master's
/// announcement (identifier 0x008) opens, and seals its status frames.
/// `key` points to the 16-byte provisioned key; `session_floor` is the last
/// session counter the joint accepted, kept in non-volatile memory (0 when
/// provisioned; read it back with [`mdlg_joint_session_floor`] after each
/// announcement and store it).
///
/// Cost: a copy. Call once after [`mdlg_joint_init`], not from an interrupt
/// that may preempt another call on this joint.
///
/// # Safety
/// `j` is NULL or an initialised joint; `key` is NULL or points to 16
/// readable bytes.
#[no_mangle]
pub unsafe extern "C" fn mdlg_joint_secure(
    j: *mut MdlgJoint,
    key: *const u8,
    session_floor: u32,
) -> MdlgStatus {
    if key.is_null() {
        return MdlgStatus::Null;
    }
    // SAFETY: forwarded contract of this function.
    let s = match unsafe { state(j) } {
        Ok(s) => s,
        Err(e) => return e,
    };
    let mut k = [0u8; 16];
    // SAFETY: `key` is non-NULL and points to 16 readable bytes (contract).
    k.copy_from_slice(unsafe { core::slice::from_raw_parts(key, 16) });
    s.interp.secure(mdlg_secure::Key(k), session_floor);
    MdlgStatus::Ok
}

/// The last session counter the joint accepted (to store in non-volatile
/// memory), or 0 when the secured mode is off or `j` is not an initialised
/// joint.
///
/// Cost: a read. Any context that may call [`mdlg_joint_tick`].
///
/// # Safety
/// `j` is NULL or an initialised joint.
#[no_mangle]
pub unsafe extern "C" fn mdlg_joint_session_floor(j: *mut MdlgJoint) -> u32 {
    // SAFETY: forwarded contract of this function.
    match unsafe { state(j) } {
        Ok(s) => s.interp.session_floor().unwrap_or(0),
        Err(_) => 0,
    }
}

/// 64-bit words of an [`MdlgDecoder`].
pub const MDLG_DECODER_WORDS: usize = 96;

/// Bytes of an [`MdlgDecoder`] (checked at compile time on every target).
pub const MDLG_DECODER_SIZE: usize = MDLG_DECODER_WORDS * 8;

/// Coefficients of a segment at most.
pub const MDLG_MAX_COEFS: usize = 23;

const _: () = assert!(MDLG_MAX_COEFS == mdlg_core::poly::MAX_COEFS);

/// Most phases of a jerk-profile segment ([`MdlgSegment::has_profile`]).
pub const MDLG_MAX_PHASES: usize = 12;
const _: () = assert!(MDLG_MAX_PHASES == mdlg_core::poly::MAX_PHASES);

/// A segment-stream decoder for a drive that runs its own loop: segment
/// frames in, this joint's segments out ([`MdlgSegment`], evaluated with
/// [`mdlg_segment_eval`]); the drive handles control, time and stops
/// itself. Caller-owned like [`MdlgJoint`]: [`MDLG_DECODER_SIZE`] bytes,
/// initialised with [`mdlg_decoder_init`].
#[repr(C)]
pub struct MdlgDecoder {
    /// The state's bytes: opaque, touched only by these calls.
    pub _opaque: [u64; MDLG_DECODER_WORDS],
}

/// What lives in an [`MdlgDecoder`]'s bytes.
#[repr(C)]
struct DecoderState {
    /// [`DECODER_MAGIC`] once initialised.
    magic: u32,
    joint: u8,
    reader: mdlg_wire::msg::SegmentReader,
    dec: mdlg_core::stream::JointDecoder,
}

const DECODER_MAGIC: u32 = 0x4D44_4443; // "MDDC"

const _: () = assert!(core::mem::size_of::<DecoderState>() <= MDLG_DECODER_SIZE);
const _: () = assert!(core::mem::align_of::<DecoderState>() <= MDLG_JOINT_ALIGN);

/// One segment of a joint's reference: `t0 .. t0 + dur` on the stream's
/// clock \[s\], from the state it inherits, `n` coefficients on the
/// stream's basis, an optional time warp or time law. Evaluate it with
/// [`mdlg_segment_eval`]; its fields are for logging and checks.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MdlgSegment {
    /// Start \[s, stream time\].
    pub t0: f64,
    /// Duration \[s\], > 0.
    pub dur: f64,
    /// Start position \[rad\], velocity \[rad/s\], acceleration \[rad/s²\].
    pub p0: f64,
    /// Start velocity.
    pub v0: f64,
    /// Start acceleration.
    pub a0: f64,
    /// Time warp, −1 ..= 1 (0: none).
    pub warp: f64,
    /// Coefficients \[rad\] (the first `n`).
    pub c: [f64; MDLG_MAX_COEFS],
    /// Coefficients in use.
    pub n: u8,
    /// Continuity order (0, 1 or 2).
    pub cont: u8,
    /// The segment runs on a time law (the four `law_` fields).
    pub has_law: bool,
    /// Law: end of the speed ramp-up \[1/4096 of the segment\].
    pub law_ta: u16,
    /// Law: length of the ramp-down \[1/4096\].
    pub law_te: u16,
    /// Law: start speed \[1/16384 of cruise\].
    pub law_s0: u16,
    /// Law: end speed \[1/16384 of cruise\].
    pub law_s1: u16,
    /// The segment is a jerk profile (the `jerk` and `phase_` fields; then
    /// `n` is 0): phases of jerk `phase_dir[i] · jerk` from
    /// `phase_start[i]` (1/1024 tick from the segment's start) to the next
    /// start, the last to the end, over `ticks` ticks.
    pub has_profile: bool,
    /// Profile: phases in use, 1 ..= [`MDLG_MAX_PHASES`].
    pub phases: u8,
    /// Profile: each phase's jerk direction, −1, 0 or +1.
    pub phase_dir: [i8; MDLG_MAX_PHASES],
    /// Profile: the jerk magnitude \[rad per tick³\].
    pub jerk: f32,
    /// Profile: the segment's length \[ticks\].
    pub ticks: u32,
    /// Profile: each phase's start \[1/1024 tick\].
    pub phase_start: [u32; MDLG_MAX_PHASES],
}

fn segment_out(s: &mdlg_core::poly::Segment) -> MdlgSegment {
    let law = s.law.unwrap_or(mdlg_core::poly::Law {
        ta: 0,
        te: 0,
        s0: 0,
        s1: 0,
    });
    MdlgSegment {
        t0: s.t0,
        dur: s.dur,
        p0: s.start.p,
        v0: s.start.v,
        a0: s.start.a,
        warp: s.warp,
        c: s.c,
        n: s.n as u8,
        cont: s.cont.order() as u8,
        has_law: s.law.is_some(),
        law_ta: law.ta,
        law_te: law.te,
        law_s0: law.s0,
        law_s1: law.s1,
        has_profile: s.profile.is_some(),
        phases: s.profile.map_or(0, |p| p.n),
        phase_dir: s.profile.map_or([0; MDLG_MAX_PHASES], |p| p.dir),
        jerk: s.profile.map_or(0.0, |p| p.jerk),
        ticks: s.profile.map_or(0, |p| p.ticks),
        phase_start: s.profile.map_or([0; MDLG_MAX_PHASES], |p| p.start),
    }
}

fn segment_in(m: &MdlgSegment) -> Option<mdlg_core::poly::Segment> {
    let cont = mdlg_core::poly::Continuity::from_order(m.cont)?;
    let law = m.has_law.then_some(mdlg_core::poly::Law {
        ta: m.law_ta,
        te: m.law_te,
        s0: m.law_s0,
        s1: m.law_s1,
    });
    let profile = m.has_profile.then_some(mdlg_core::poly::JerkProfile {
        jerk: m.jerk,
        n: m.phases,
        dir: m.phase_dir,
        start: m.phase_start,
        ticks: m.ticks,
    });
    let ok = usize::from(m.n) <= MDLG_MAX_COEFS
        && profile.is_none_or(|p| p.is_valid())
        && m.dur.is_finite()
        && m.dur > 0.0
        && m.t0.is_finite()
        && (-1.0..=1.0).contains(&m.warp)
        && law.is_none_or(|l| l.is_valid());
    ok.then_some(mdlg_core::poly::Segment {
        t0: m.t0,
        dur: m.dur,
        start: mdlg_core::poly::State {
            p: m.p0,
            v: m.v0,
            a: m.a0,
        },
        cont,
        n: usize::from(m.n),
        c: m.c,
        warp: m.warp,
        law,
        profile,
    })
}

/// The initialised decoder behind `d`.
///
/// # Safety
/// `d` is NULL or points to an [`MdlgDecoder`] the caller owns and does
/// not touch during the call.
unsafe fn decoder<'a>(d: *mut MdlgDecoder) -> Result<&'a mut DecoderState, MdlgStatus> {
    if d.is_null() {
        return Err(MdlgStatus::Null);
    }
    if (d as usize) % MDLG_JOINT_ALIGN != 0 {
        return Err(MdlgStatus::Misaligned);
    }
    // SAFETY: non-null, aligned, MDLG_DECODER_SIZE ≥ size_of::<DecoderState>()
    // bytes the caller owns; `magic` is the first field of the `repr(C)`
    // state and any bit pattern is a valid `u32`.
    let magic = unsafe { core::ptr::read(d.cast::<u32>()) };
    if magic != DECODER_MAGIC {
        return Err(MdlgStatus::Uninit);
    }
    // SAFETY: the magic is only ever set by `mdlg_decoder_init`, which wrote
    // a whole valid state; the caller gives exclusive access for the call.
    Ok(unsafe { &mut *d.cast::<DecoderState>() })
}

/// Initialises (or resets) the decoder at `d` for joint `joint` of the
/// stream, whose time 0 is `t0` \[s\] on the drive's clock.
///
/// Cost: writes the state (about [`MDLG_DECODER_SIZE`] bytes). Same
/// context rules as [`mdlg_joint_init`].
///
/// # Safety
/// `d` is NULL or points to [`MDLG_DECODER_SIZE`] writable bytes the
/// caller owns.
#[no_mangle]
pub unsafe extern "C" fn mdlg_decoder_init(d: *mut MdlgDecoder, joint: u8, t0: f64) -> MdlgStatus {
    if d.is_null() {
        return MdlgStatus::Null;
    }
    if (d as usize) % MDLG_JOINT_ALIGN != 0 {
        return MdlgStatus::Misaligned;
    }
    if !t0.is_finite() {
        return MdlgStatus::BadConfig;
    }
    let s = DecoderState {
        magic: DECODER_MAGIC,
        joint,
        reader: mdlg_wire::msg::SegmentReader::new(),
        dec: mdlg_core::stream::JointDecoder::new(joint, t0),
    };
    // SAFETY: non-null, aligned (checked), and MDLG_DECODER_SIZE writable
    // bytes the caller owns; `write` neither reads nor drops the old bytes.
    unsafe { d.cast::<DecoderState>().write(s) };
    MdlgStatus::Ok
}

/// Decodes one received segment frame (identifier 0x100): this joint's new
/// segments, in order, go to `out[0 .. *count]` (at most `cap`). All or
/// nothing: a frame that does not decode, that comes out of order, or
/// whose segments for this joint exceed `cap` changes nothing (status
/// [`MdlgStatus::Decode`], or [`MdlgStatus::QueueFull`] with `*count` set
/// to the room needed); a repetition of an accepted frame gives 0
/// segments. Other frames are [`MdlgStatus::Decode`]. Streams that use
/// learned atoms need the interpreter ([`mdlg_joint_on_frame`]): their
/// atom rows are refused here.
///
/// Cost: checks the frame's rows in one pass (as [`mdlg_joint_on_frame`]
/// does), then reads them again building this joint's segments only. Uses
/// about 1.5 kB of stack (a row and the frame's bits). Same context rules.
///
/// # Safety
/// `d` is NULL or an initialised decoder; `data` points to `len` readable
/// bytes (or is NULL with `len` 0); `out` points to `cap` writable
/// segments (or is NULL with `cap` 0); `count` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn mdlg_decoder_on_frame(
    d: *mut MdlgDecoder,
    id: u32,
    data: *const u8,
    len: usize,
    out: *mut MdlgSegment,
    cap: usize,
    count: *mut usize,
) -> MdlgStatus {
    // SAFETY: forwarded contract of this function.
    let s = match unsafe { decoder(d) } {
        Ok(s) => s,
        Err(e) => return e,
    };
    if count.is_null() || (data.is_null() && len > 0) || (out.is_null() && cap > 0) {
        return MdlgStatus::Null;
    }
    if len > MDLG_FRAME_MAX || id > 0x7FF {
        return MdlgStatus::BadFrame;
    }
    let bytes: &[u8] = if len == 0 {
        &[]
    } else {
        // SAFETY: non-null with `len` ≤ 64 readable bytes (the contract).
        unsafe { core::slice::from_raw_parts(data, len) }
    };
    let mut frame = FdFrame::EMPTY;
    if frame.set(id as u16, bytes).is_err() {
        return MdlgStatus::BadFrame;
    }
    let Ok(mdlg_wire::msg::Message::Segments(seg)) = mdlg_wire::msg::decode(&frame) else {
        return MdlgStatus::Decode;
    };
    let behind = s.reader.next_seq().wrapping_sub(seg.seq);
    if behind != 0 && behind < 0x8000 {
        // A repetition of a frame already accepted.
        // SAFETY: non-null and writable (the contract).
        unsafe { count.write(0) };
        return MdlgStatus::Ok;
    }
    let joint = usize::from(s.joint);
    let (mut mine, mut atoms) = (0usize, false);
    let mut rows = mdlg_wire::msg::FrameRows::default();
    let mut row = mdlg_core::stream::Row::default();
    let checked = s.reader.check_into(&seg, &mut row, &mut rows, |c, r| {
        mine += usize::from(r.members >> joint & 1);
        // Atom blocks need the interpreter's alphabet.
        atoms |= mdlg_core::stream::usable_atoms(c, r, None).is_err();
    });
    let Ok(checked) = checked else {
        return MdlgStatus::Decode;
    };
    // A stream without this joint is refused.
    if checked.config().joints <= s.joint {
        return MdlgStatus::Decode;
    }
    if atoms {
        return MdlgStatus::Decode;
    }
    if mine > cap {
        // SAFETY: non-null and writable (the contract).
        unsafe { count.write(mine) };
        return MdlgStatus::QueueFull;
    }
    if s.reader.commit(&checked, &rows).is_err() {
        return MdlgStatus::Decode;
    }
    if let Some(st) = rows.start() {
        // Checked above: the stream has this joint.
        if s.dec.start(st).is_err() {
            return MdlgStatus::Decode;
        }
    }
    let Some(cfg) = s.dec.config().copied() else {
        return MdlgStatus::Decode;
    };
    let mut n = 0usize;
    let mut row_err = false;
    let need = cfg.pred.needs(joint);
    while let Some(read) = rows.next_row_with(&cfg, s.dec.schedule().members(), &mut row, need) {
        // Checked when the frame was accepted: these succeed.
        match read.and_then(|()| s.dec.row(&row, None)) {
            Ok(Some(seg)) if n < cap => {
                // SAFETY: n < cap, and `out` points to `cap` writable
                // segments (the contract).
                unsafe { out.add(n).write(segment_out(&seg)) };
                n += 1;
            }
            Ok(_) => {}
            Err(_) => row_err = true,
        }
    }
    // SAFETY: non-null and writable (the contract).
    unsafe { count.write(n) };
    if row_err {
        MdlgStatus::Decode
    } else {
        MdlgStatus::Ok
    }
}

/// The reference of segment `s` at stream time `t` \[s\] (clamped to the
/// segment): position, velocity and acceleration into `out[0..3]`,
/// computed as the MDLg interpreter computes them (bit for bit).
///
/// Cost: one segment evaluation (the bulk of [`mdlg_joint_tick`]'s). Any
/// context; no state.
///
/// # Safety
/// `s` is NULL or readable; `out` is NULL or points to 3 writable doubles.
#[no_mangle]
pub unsafe extern "C" fn mdlg_segment_eval(
    s: *const MdlgSegment,
    t: f64,
    out: *mut f64,
) -> MdlgStatus {
    if s.is_null() || out.is_null() {
        return MdlgStatus::Null;
    }
    // SAFETY: non-null and readable (the contract).
    let m = unsafe { s.read() };
    let Some(seg) = segment_in(&m) else {
        return MdlgStatus::BadConfig;
    };
    let st = seg.eval(t);
    // SAFETY: non-null and points to 3 writable doubles (the contract).
    unsafe {
        out.write(st.p);
        out.add(1).write(st.v);
        out.add(2).write(st.a);
    }
    MdlgStatus::Ok
}

/// A static, NUL-terminated English description of a status code (also of
/// codes no call returns: "unknown status").
///
/// Cost: a table lookup. Any context, any thread.
#[no_mangle]
pub extern "C" fn mdlg_strerror(status: i32) -> *const c_char {
    let s: &'static [u8] = match status {
        0 => b"ok\0",
        1 => b"a pointer argument was NULL\0",
        2 => b"joint storage not aligned to MDLG_JOINT_ALIGN\0",
        3 => b"joint not initialised (mdlg_joint_init)\0",
        4 => b"configuration value out of range\0",
        5 => b"frame length or identifier not valid for CAN-FD\0",
        6 => b"frame does not decode; nothing changed\0",
        7 => b"segment queue full; nothing changed, the master resends\0",
        8 => b"the stream has no segments for this joint\0",
        9 => b"new stream or atoms while one is playing\0",
        10 => b"setup transfer out of order, too long or bad CRC\0",
        11 => b"learned atoms do not parse\0",
        12 => b"no status frame due\0",
        13 => b"fault code out of range\0",
        14 => b"frame failed authentication (secured mode); not parsed\0",
        _ => b"unknown status\0",
    };
    s.as_ptr().cast()
}

/// The `panic-handler` feature: a C image has no std; a panic (none is
/// reachable from valid or invalid input) stops the core here.
#[cfg(all(feature = "panic-handler", not(test)))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo<'_>) -> ! {
    loop {
        core::hint::spin_loop();
    }
}

/// A host build of the C library links the pre-built `core`, whose
/// unwind tables name this personality routine; nothing here unwinds
/// (panics abort), so it is never called. Firmware targets abort on panic
/// and do not reference it.
#[cfg(all(feature = "panic-handler", not(test), not(target_os = "none")))]
#[no_mangle]
extern "C" fn rust_eh_personality() {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_fits_and_calls_refuse_bad_pointers() {
        std::println!("State {} bytes", core::mem::size_of::<State>());
        let mut j = MdlgJoint {
            _opaque: [0; MDLG_JOINT_WORDS],
        };
        let mut cfg = default_config();
        // SAFETY: valid pointers to owned locals.
        unsafe {
            assert_eq!(
                mdlg_joint_tick(
                    &mut j,
                    0,
                    core::ptr::null(),
                    &mut MdlgTick {
                        position: 0.0,
                        velocity: 0.0,
                        acceleration: 0.0,
                        mode: MdlgMode::Idle,
                        fault: MdlgFault::None,
                        status_due: false,
                    }
                ),
                MdlgStatus::Uninit
            );
            assert_eq!(
                mdlg_joint_init(core::ptr::null_mut(), &cfg),
                MdlgStatus::Null
            );
            cfg.stop_accel = f64::NAN;
            assert_eq!(mdlg_joint_init(&mut j, &cfg), MdlgStatus::BadConfig);
            cfg = default_config();
            assert_eq!(mdlg_joint_init(&mut j, &cfg), MdlgStatus::Ok);
            assert_eq!(
                mdlg_joint_on_frame(&mut j, 0x100, [0u8; 9].as_ptr(), 9, 0),
                MdlgStatus::BadFrame
            );
            assert_eq!(
                mdlg_joint_on_frame(&mut j, 0x100, [0xFFu8; 8].as_ptr(), 8, 0),
                MdlgStatus::Decode
            );
            assert_eq!(
                mdlg_joint_on_frame(&mut j, 0x800, [0u8; 8].as_ptr(), 8, 0),
                MdlgStatus::BadFrame
            );
            assert_eq!(mdlg_joint_raise(&mut j, 99, 0), MdlgStatus::BadFault);
            assert_eq!(mdlg_joint_queued(&mut j), 0);
        }
        for code in 0..20 {
            assert!(!mdlg_strerror(code).is_null());
        }
    }
}
