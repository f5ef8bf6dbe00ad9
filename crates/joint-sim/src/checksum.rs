//! Plays a recorded frame sequence (a candump log) through one interpreter
//! per joint at the servo rate and folds the rebuilt references into a
//! checksum. The firmware under QEMU and the host example run this same
//! code, so their lines must agree.

use mdlg_wire::candump::parse_line;

use crate::interp::{Config, Interpreter, Mode};

/// FNV-1a, 32 bits, over bytes.
#[derive(Debug, Clone, Copy)]
pub struct Fnv1a(pub u32);

impl Default for Fnv1a {
    fn default() -> Self {
        Self(0x811C_9DC5)
    }
}

impl Fnv1a {
    /// Folds bytes in.
    pub fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u32::from(b);
            self.0 = self.0.wrapping_mul(0x0100_0193);
        }
    }
}

/// Result of a playback.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Playback {
    /// FNV-1a of every reference position (f64 bits, little-endian), joint
    /// by joint within each tick.
    pub checksum: u32,
    /// Reference samples folded in (ticks × joints).
    pub samples: u32,
    /// Log lines that failed to parse or frames the interpreters refused.
    pub rejected: u32,
}

/// Segment queue capacity used by [`play_log`]: the recordings' streams
/// queue at most two segments per joint, and six interpreters with this
/// queue must fit a 64 KiB Cortex-M3's stack (`firmware/joint-fw`; 8 no
/// longer did once segments could carry a jerk profile).
pub const QUEUE: usize = 4;

/// The key of the secured recordings (`assets/frames/*-secured.log`): a
/// published test key, never one to provision.
pub const RECORDING_KEY: mdlg_secure::Key = mdlg_secure::Key(*b"mdlg-test-key-01");

/// Plays `log` (frames stamped with their local arrival times) to `J`
/// joints, ticking every `tick_us` from the first frame until every joint
/// has finished or stopped, or `max_ticks` ticks.
pub fn play_log<const J: usize>(log: &str, tick_us: u64, max_ticks: u32) -> Playback {
    play_log_with::<J>(log, tick_us, max_ticks, None)
}

/// [`play_log`] with the joints in the secured mode when `key` is given
/// (session floor 0).
pub fn play_log_with<const J: usize>(
    log: &str,
    tick_us: u64,
    max_ticks: u32,
    key: Option<mdlg_secure::Key>,
) -> Playback {
    // Built in place, one at a time: `core::array::from_fn` builds the
    // whole array beside its destination first, twice the interpreters'
    // RAM on the stack, which a 64 KiB Cortex-M3 does not have for six.
    let mut slots: [Option<Interpreter<QUEUE>>; J] = [const { None }; J];
    for (j, s) in slots.iter_mut().enumerate() {
        let mut ip = Interpreter::new(Config {
            joint: j as u8,
            status_period_us: 0,
            ..Config::default()
        });
        if let Some(k) = key {
            ip.secure(k, 0);
        }
        *s = Some(ip);
    }
    let mut lines = log.lines().filter(|l| !l.trim().is_empty()).peekable();
    let mut h = Fnv1a::default();
    let mut samples = 0u32;
    let mut rejected = 0u32;
    let mut now = 0u64;
    for _ in 0..max_ticks {
        // Deliver every frame that arrived by now.
        while let Some(line) = lines.peek() {
            match parse_line(line) {
                Ok((t, _, f)) => {
                    if t > now {
                        break;
                    }
                    for ip in slots.iter_mut().flatten() {
                        if ip.on_frame(&f, t * 1000).is_err() {
                            rejected += 1;
                        }
                    }
                }
                Err(_) => rejected += 1,
            }
            lines.next();
        }
        let mut all_done = lines.peek().is_none();
        for ip in slots.iter_mut().flatten() {
            let t = ip.tick(now * 1000, None);
            h.write(&t.reference.p.to_le_bytes());
            samples += 1;
            all_done &= matches!(t.mode, Mode::Finished | Mode::Stopped);
        }
        if all_done {
            break;
        }
        now += tick_us;
    }
    Playback {
        checksum: h.0,
        samples,
        rejected,
    }
}
