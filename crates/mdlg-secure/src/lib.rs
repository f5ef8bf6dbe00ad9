#![doc = include_str!("../README.md")]
#![no_std]
#![forbid(unsafe_code)]

use aes::Aes128;
use cmac::{Cmac, Mac};
use mdlg_wire::FdFrame;

/// Bytes of the trailer every secured frame ends in.
pub const TRAILER: usize = FV_BYTES + MAC_BYTES;
/// Bytes of the truncated freshness value.
pub const FV_BYTES: usize = 2;
/// Bytes of the truncated MAC (48 bits).
pub const MAC_BYTES: usize = 6;
/// Identifier of the session announcement (master → joints).
pub const ID_SESSION: u16 = 0x008;
/// Payload bytes of a session announcement.
pub const SESSION_LEN: usize = 20;

/// Identifiers with a freshness counter: estop, control, time sync, the
/// setup transfer, the segment stream and the sixteen status identifiers.
const SLOTS: usize = 21;

fn slot(id: u16) -> Option<usize> {
    Some(match id {
        0x000 => 0,
        0x010 => 1,
        0x020 => 2,
        0x080 => 3,
        0x100 => 4,
        0x200..=0x20f => 5 + usize::from(id - 0x200),
        _ => return None,
    })
}

/// Why a frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum AuthError {
    /// No session yet: only an announcement can be accepted.
    #[error("no session: frame refused before a session announcement")]
    NoSession,
    /// The identifier is not one the secured mode covers.
    #[error("identifier {0:#05x} is not secured")]
    UnknownId(u16),
    /// The payload is too short to hold a trailer.
    #[error("payload of {0} bytes cannot hold the {TRAILER}-byte trailer")]
    Short(usize),
    /// The MAC does not match (forged, corrupted, replayed or of another
    /// session).
    #[error("MAC mismatch")]
    BadMac,
    /// A session announcement whose counter is not above the last accepted
    /// one (a replayed or stale announcement).
    #[error("session {found} is not after session {last}")]
    StaleSession {
        /// The last accepted session counter.
        last: u32,
        /// The announced one.
        found: u32,
    },
    /// The sender's message counter for this identifier is exhausted: a new
    /// session is needed.
    #[error("message counter exhausted: start a new session")]
    CounterExhausted,
}

/// A provisioned 128-bit key, shared by the master and the joints of one
/// arm.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Key(pub [u8; 16]);

impl core::fmt::Debug for Key {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("Key(..)")
    }
}

/// What [`Secure::open`] accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Opened {
    /// A frame of this session: parse it with the trailer's length.
    Frame,
    /// A new session began (counter given): every message counter reset.
    Session(u32),
    /// A repetition of the open session's own announcement (the master
    /// sends it more than once against loss): nothing changed.
    Repeat,
}

/// Counts of what [`Secure::open`] refused.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AuthStats {
    /// Frames that failed authentication (bad MAC, no session, malformed).
    pub rejected: u32,
    /// Announcements refused as stale (a counter at or below the last
    /// accepted one, other than the open session's own repetitions).
    pub stale_sessions: u32,
    /// Frames accepted (a repeated announcement is not counted).
    pub accepted: u32,
    /// Repetitions of the open session's announcement.
    pub repeats: u32,
}

/// Keys are kept as bytes and expanded per MAC: an expanded AES key is
/// hundreds of bytes (16-byte aligned where AES-NI is detected), too much
/// for a joint's caller-owned state.
#[derive(Clone)]
struct Session {
    counter: u32,
    nonce: [u8; 8],
    key: [u8; 16],
}

/// One node's secured-mode state: its provisioned key, the session, its
/// message counters (sent and accepted, per identifier).
#[derive(Clone)]
pub struct Secure {
    root: [u8; 16],
    session: Option<Session>,
    /// The last session counter accepted (or announced).
    floor: u32,
    tx: [u32; SLOTS],
    rx: [u32; SLOTS],
    stats: AuthStats,
}

impl core::fmt::Debug for Secure {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Secure")
            .field("session", &self.session.as_ref().map(|s| s.counter))
            .field("floor", &self.floor)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

fn cmac(key: &[u8; 16]) -> Cmac<Aes128> {
    // A 16-byte key is the one length AES-128 takes: cannot fail.
    <Cmac<Aes128> as Mac>::new_from_slice(key).unwrap_or_else(|_| unreachable!())
}

/// The session key for `counter` and `nonce` (NIST SP 800-108 counter
/// mode, PRF AES-CMAC under the provisioned key, one 128-bit block).
fn session_key(root: &[u8; 16], counter: u32, nonce: &[u8; 8]) -> [u8; 16] {
    let mut m = cmac(root);
    m.update(&[1]);
    m.update(b"MDLg session");
    m.update(&[0]);
    m.update(&counter.to_le_bytes());
    m.update(nonce);
    m.update(&[0x00, 0x80]);
    m.finalize().into_bytes().into()
}

fn tag(key: &[u8; 16], id: u16, body: &[u8], session: u32, counter: u32) -> [u8; MAC_BYTES] {
    let mut m = cmac(key);
    m.update(&id.to_le_bytes());
    m.update(&[body.len() as u8]);
    m.update(body);
    m.update(&session.to_le_bytes());
    m.update(&counter.to_le_bytes());
    let full = m.finalize().into_bytes();
    let mut t = [0u8; MAC_BYTES];
    t.copy_from_slice(&full[..MAC_BYTES]);
    t
}

/// Compares in time independent of where the bytes differ.
fn same(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

impl Secure {
    /// A node holding `key` whose last accepted session counter is `floor`
    /// (0 for a new node; a joint reloads it from non-volatile memory).
    pub fn new(key: Key, floor: u32) -> Self {
        Self {
            root: key.0,
            session: None,
            floor,
            tx: [0; SLOTS],
            rx: [0; SLOTS],
            stats: AuthStats::default(),
        }
    }

    /// The session counter in use, if a session is open.
    pub fn session(&self) -> Option<u32> {
        self.session.as_ref().map(|s| s.counter)
    }

    /// The last session counter accepted or announced: what a joint must
    /// keep in non-volatile memory before acting on the session.
    pub fn floor(&self) -> u32 {
        self.floor
    }

    /// What was refused and accepted so far.
    pub fn stats(&self) -> AuthStats {
        self.stats
    }

    /// Opens session `counter` (above every earlier one) with a fresh
    /// `nonce` and returns its announcement, for the master.
    pub fn announce(&mut self, counter: u32, nonce: [u8; 8]) -> Result<FdFrame, AuthError> {
        if counter <= self.floor {
            return Err(AuthError::StaleSession {
                last: self.floor,
                found: counter,
            });
        }
        let mut d = [0u8; SESSION_LEN];
        d[..4].copy_from_slice(&counter.to_le_bytes());
        d[4..12].copy_from_slice(&nonce);
        let body = SESSION_LEN - TRAILER;
        let t = tag(&self.root, ID_SESSION, &d[..body], counter, 0);
        d[body + FV_BYTES..].copy_from_slice(&t);
        self.begin(counter, &nonce);
        FdFrame::new(ID_SESSION, &d).map_err(|_| AuthError::Short(SESSION_LEN))
    }

    fn begin(&mut self, counter: u32, nonce: &[u8; 8]) {
        let k = session_key(&self.root, counter, nonce);
        self.session = Some(Session {
            counter,
            nonce: *nonce,
            key: k,
        });
        self.floor = counter;
        self.tx = [0; SLOTS];
        self.rx = [0; SLOTS];
    }

    /// Seals `f` in place of its last [`TRAILER`] bytes (which the encoder
    /// left for it: `mdlg_wire::msg::encode_with`), with the next message
    /// counter of its identifier.
    pub fn seal(&mut self, f: &FdFrame) -> Result<FdFrame, AuthError> {
        let (g, i, counter) = self.sealed(f)?;
        self.tx[i] = counter;
        Ok(g)
    }

    /// What [`Self::seal`] would send now, without using the counter: for
    /// a sender that must know a frame's exact bits (its length on the bus
    /// depends on their stuffing) before it stamps it.
    pub fn peek_seal(&self, f: &FdFrame) -> Result<FdFrame, AuthError> {
        self.sealed(f).map(|(g, _, _)| g)
    }

    fn sealed(&self, f: &FdFrame) -> Result<(FdFrame, usize, u32), AuthError> {
        let s = self.session.as_ref().ok_or(AuthError::NoSession)?;
        let i = slot(f.id()).ok_or(AuthError::UnknownId(f.id()))?;
        let d = f.data();
        if d.len() < TRAILER {
            return Err(AuthError::Short(d.len()));
        }
        let counter = self.tx[i]
            .checked_add(1)
            .ok_or(AuthError::CounterExhausted)?;
        let body = d.len() - TRAILER;
        let t = tag(&s.key, f.id(), &d[..body], s.counter, counter);
        let mut out = [0u8; 64];
        out[..body].copy_from_slice(&d[..body]);
        out[body..body + FV_BYTES].copy_from_slice(&(counter as u16).to_le_bytes());
        out[body + FV_BYTES..d.len()].copy_from_slice(&t);
        let g = FdFrame::new(f.id(), &out[..d.len()]).map_err(|_| AuthError::Short(d.len()))?;
        Ok((g, i, counter))
    }

    /// Checks a received frame before anything parses it: a session
    /// announcement (which opens the session it names if it is newer than
    /// the last), or a frame of the open session with a fresh counter and
    /// its MAC. A refused frame changes nothing but the counts.
    pub fn open(&mut self, f: &FdFrame) -> Result<Opened, AuthError> {
        let r = self.check(f);
        match r {
            Ok(Opened::Repeat) => self.stats.repeats += 1,
            Ok(_) => self.stats.accepted += 1,
            Err(AuthError::StaleSession { .. }) => self.stats.stale_sessions += 1,
            Err(_) => self.stats.rejected += 1,
        }
        r
    }

    fn check(&mut self, f: &FdFrame) -> Result<Opened, AuthError> {
        let d = f.data();
        if d.len() < TRAILER {
            return Err(AuthError::Short(d.len()));
        }
        let body = d.len() - TRAILER;
        let fv = u16::from_le_bytes([d[body], d[body + 1]]);
        let mac = &d[body + FV_BYTES..];
        if f.id() == ID_SESSION {
            if d.len() != SESSION_LEN || fv != 0 {
                return Err(AuthError::BadMac);
            }
            let counter = u32::from_le_bytes([d[0], d[1], d[2], d[3]]);
            if !same(&tag(&self.root, ID_SESSION, &d[..body], counter, 0), mac) {
                return Err(AuthError::BadMac);
            }
            let mut nonce = [0u8; 8];
            nonce.copy_from_slice(&d[4..12]);
            if self
                .session
                .as_ref()
                .is_some_and(|s| s.counter == counter && s.nonce == nonce)
            {
                return Ok(Opened::Repeat);
            }
            if counter <= self.floor {
                return Err(AuthError::StaleSession {
                    last: self.floor,
                    found: counter,
                });
            }
            self.begin(counter, &nonce);
            return Ok(Opened::Session(counter));
        }
        let i = slot(f.id()).ok_or(AuthError::UnknownId(f.id()))?;
        let s = self.session.as_ref().ok_or(AuthError::NoSession)?;
        // The least counter above the last accepted one with these low bits.
        let last = self.rx[i];
        let mut counter = (last & !0xffff) | u32::from(fv);
        if counter <= last {
            counter = counter.checked_add(0x1_0000).ok_or(AuthError::BadMac)?;
        }
        if !same(&tag(&s.key, f.id(), &d[..body], s.counter, counter), mac) {
            return Err(AuthError::BadMac);
        }
        self.rx[i] = counter;
        Ok(Opened::Frame)
    }
}

#[cfg(test)]
mod tests;
