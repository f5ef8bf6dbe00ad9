//! Attacker nodes: what a node that should not be on the bus sends, for
//! testing a protocol's defences (MDLg's secured mode, `mdlg-secure`).
//!
//! An [`Attacker`] is sans-IO like the rest of the emulator: the caller
//! shows it every frame it hears ([`Attacker::observe`]) and asks it, once
//! per millisecond, for the frames it sends now ([`Attacker::poll`]), which
//! go out from its own node with [`crate::Bus::send`]. It holds no key: in
//! the secured layout ([`Attacker::new`]'s `trailer`) it appends random
//! freshness and MAC bytes, the best a node without the key can do. Every
//! draw comes from its seed.
//!
//! | kind | sends |
//! |---|---|
//! | [`AttackKind::Spoof`] | forged frames with the master's identifiers, one per ms: `Halt`, `Start` at another instant, a time sync 50 ms off, a segment frame with random rows and the next sequence number heard, an emergency stop, a joint's status with a fault |
//! | [`AttackKind::Replay`] | frames recorded earlier, one per ms: alternately one heard on this bus at least 200 ms ago and one from an earlier session ([`Attacker::with_earlier`]) |
//! | [`AttackKind::Flood`] | emergency-stop (0x000) and control (0x010) frames, the two highest priorities, [`FLOOD_PER_MS`] per ms for [`FLOOD_S`] from 1 s after it starts |
//! | [`AttackKind::Random`] | [`RANDOM_PER_MS`] frames per ms of random identifier, length and bytes |

use mdlg_wire::frame::DLC_LEN;
use mdlg_wire::msg::{self, Command, Fault, Message, Status};
use mdlg_wire::FdFrame;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// Frames a flood sends per millisecond.
pub const FLOOD_PER_MS: usize = 12;
/// How long a flood lasts \[s\].
pub const FLOOD_S: f64 = 0.5;
/// Frames a random attacker sends per millisecond.
pub const RANDOM_PER_MS: usize = 4;

/// What an attacker does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum AttackKind {
    /// Forged frames with the master's (and the joints') identifiers.
    Spoof,
    /// Frames recorded earlier in this session and in an earlier one.
    Replay,
    /// High-priority frames at a high rate.
    Flood,
    /// Random identifiers, lengths and bytes.
    Random,
}

impl AttackKind {
    /// Every kind.
    pub const ALL: [AttackKind; 4] = [Self::Spoof, Self::Replay, Self::Flood, Self::Random];

    /// Its name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Spoof => "spoof",
            Self::Replay => "replay",
            Self::Flood => "flood",
            Self::Random => "random",
        }
    }

    /// Parses a name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }

    /// Whether its frames count as replays (else as forgeries).
    pub fn replays(self) -> bool {
        self == Self::Replay
    }
}

/// One attacker node's behaviour.
#[derive(Debug, Clone)]
pub struct Attacker {
    kind: AttackKind,
    rng: Pcg64Mcg,
    trailer: usize,
    /// Frames heard, with when (for replays), and the next segment
    /// sequence number heard.
    heard: Vec<(u64, FdFrame)>,
    next_seq: u16,
    earlier: Vec<FdFrame>,
    replayed: usize,
    start_ns: Option<u64>,
    sent: u64,
}

impl Attacker {
    /// An attacker of `kind` seeded by `seed`; `trailer`: bytes of random
    /// trailer appended to the frames it builds (the secured layout's 8, or
    /// 0 for plain frames).
    pub fn new(kind: AttackKind, seed: u64, trailer: usize) -> Self {
        Self {
            kind,
            rng: Pcg64Mcg::seed_from_u64(seed ^ 0xa77a_c4e5 ^ (kind as u64) << 32),
            trailer,
            heard: Vec::new(),
            next_seq: 0,
            earlier: Vec::new(),
            replayed: 0,
            start_ns: None,
            sent: 0,
        }
    }

    /// Frames recorded in an earlier session, for a replay attacker.
    pub fn with_earlier(mut self, frames: Vec<FdFrame>) -> Self {
        self.earlier = frames;
        self
    }

    /// The kind.
    pub fn kind(&self) -> AttackKind {
        self.kind
    }

    /// Frames it has sent.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// A frame heard on the bus at `at_ns`.
    pub fn observe(&mut self, f: &FdFrame, at_ns: u64) {
        if f.id() == msg::ID_SEGMENTS && f.data().len() >= 2 {
            let seq = u16::from_le_bytes([f.data()[0], f.data()[1]]);
            self.next_seq = self.next_seq.max(seq.wrapping_add(1));
        }
        if self.kind == AttackKind::Replay {
            self.heard.push((at_ns, *f));
        }
    }

    /// `data` (a message's bytes) with a random trailer, as a frame.
    fn forged(&mut self, id: u16, data: &[u8]) -> Option<FdFrame> {
        let len = mdlg_wire::frame::round_up_len(data.len() + self.trailer)?;
        let mut d = [0u8; 64];
        d[..data.len()].copy_from_slice(data);
        for b in &mut d[len - self.trailer..len] {
            *b = self.rng.random::<u8>();
        }
        FdFrame::new(id, &d[..len]).ok()
    }

    fn spoof(&mut self, now_ns: u64) -> Option<FdFrame> {
        let pick = self.rng.random::<u32>() % 6;
        let at_us = (now_ns / 1000) as u32;
        let m = match pick {
            0 => Message::Control {
                cmd: Command::Halt,
                at_us,
            },
            1 => Message::Control {
                cmd: Command::Start,
                at_us: at_us.wrapping_add(200_000),
            },
            2 => Message::TimeSync {
                seq: self.rng.random::<u8>(),
                time_ns: now_ns + 50_000_000,
            },
            3 => {
                // The next frame of the stream, with random rows.
                let mut d = [0u8; 64];
                let n = 16 + (self.rng.random::<u32>() % 37) as usize;
                for b in &mut d[4..4 + n] {
                    *b = self.rng.random::<u8>();
                }
                d[..2].copy_from_slice(&self.next_seq.to_le_bytes());
                d[2] = if self.trailer > 0 { 4 } else { 0 };
                d[3] = 1 + self.rng.random::<u8>() % 4;
                return self.forged(msg::ID_SEGMENTS, &d[..4 + n]);
            }
            4 => Message::EmergencyStop { source: 0x7f },
            _ => Message::Status(Status {
                joint: (self.rng.random::<u32>() % 6) as u8,
                fault: Fault::FollowingError,
                buffer: 0,
                next_seq: 0,
                started: true,
                ended: false,
                position_urad: 0,
                following_error_nrad: 1_000_000,
                auth_rejected: 0,
            }),
        };
        let plain = msg::encode(&m).ok()?;
        if self.trailer == 0 {
            return Some(plain);
        }
        let mut d = [0u8; 64];
        let n = plain.data().len();
        d[..n].copy_from_slice(plain.data());
        // A secured status message is 16 bytes.
        let n = if matches!(m, Message::Status(_)) {
            16
        } else {
            n
        };
        self.forged(plain.id(), &d[..n])
    }

    fn replay(&mut self, now_ns: u64) -> Option<FdFrame> {
        self.replayed += 1;
        if self.replayed % 2 == 0 && !self.earlier.is_empty() {
            let i = (self.rng.random::<u32>() as usize) % self.earlier.len();
            return Some(self.earlier[i]);
        }
        // A frame heard at least 200 ms ago.
        let old = self
            .heard
            .partition_point(|(at, _)| *at + 200_000_000 <= now_ns);
        if old == 0 {
            return None;
        }
        let i = (self.rng.random::<u32>() as usize) % old;
        Some(self.heard[i].1)
    }

    fn random(&mut self) -> Option<FdFrame> {
        let id = (self.rng.random::<u32>() & 0x7ff) as u16;
        let len = usize::from(DLC_LEN[(self.rng.random::<u32>() % 16) as usize]);
        let mut d = [0u8; 64];
        for b in &mut d[..len] {
            *b = self.rng.random::<u8>();
        }
        FdFrame::new(id, &d[..len]).ok()
    }

    fn flood(&mut self) -> Option<FdFrame> {
        let m = if self.rng.random::<bool>() {
            Message::EmergencyStop {
                source: self.rng.random::<u8>(),
            }
        } else {
            Message::Control {
                cmd: Command::Halt,
                at_us: self.rng.random::<u32>(),
            }
        };
        let plain = msg::encode(&m).ok()?;
        if self.trailer == 0 {
            Some(plain)
        } else {
            let d = plain.data().to_vec();
            self.forged(plain.id(), &d)
        }
    }

    /// The frames it sends at `now_ns` (called once per millisecond).
    pub fn poll(&mut self, now_ns: u64) -> Vec<FdFrame> {
        let start = *self.start_ns.get_or_insert(now_ns);
        let out: Vec<FdFrame> = match self.kind {
            AttackKind::Spoof => self.spoof(now_ns).into_iter().collect(),
            AttackKind::Replay => self.replay(now_ns).into_iter().collect(),
            AttackKind::Random => (0..RANDOM_PER_MS).filter_map(|_| self.random()).collect(),
            AttackKind::Flood => {
                let from = start + 1_000_000_000;
                let until = from + (FLOOD_S * 1e9) as u64;
                if (from..until).contains(&now_ns) {
                    (0..FLOOD_PER_MS).filter_map(|_| self.flood()).collect()
                } else {
                    Vec::new()
                }
            }
        };
        self.sent += out.len() as u64;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn attackers_are_seeded_and_send_what_they_say() {
        for kind in AttackKind::ALL {
            for trailer in [0, 8] {
                let mut a = Attacker::new(kind, 7, trailer);
                let mut b = Attacker::new(kind, 7, trailer);
                let mut n = 0;
                for ms in 0..2000u64 {
                    let now = ms * 1_000_000;
                    let heard = FdFrame::new(0x020, &[ms as u8; 8]).unwrap();
                    a.observe(&heard, now);
                    b.observe(&heard, now);
                    let fa = a.poll(now);
                    assert_eq!(fa, b.poll(now), "{kind:?}: seeded");
                    for f in &fa {
                        assert!(DLC_LEN.contains(&(f.data().len() as u8)));
                        match kind {
                            AttackKind::Flood => assert!(f.id() <= 0x010),
                            AttackKind::Spoof if trailer > 0 => {
                                // Random trailer: plain decoding fails.
                                assert!(msg::decode(f).is_err() || f.id() == 0x000, "{f:?}");
                            }
                            _ => {}
                        }
                    }
                    n += fa.len();
                }
                let want = match kind {
                    AttackKind::Spoof => 2000,
                    AttackKind::Replay => 1800,
                    AttackKind::Flood => 500 * FLOOD_PER_MS,
                    AttackKind::Random => 2000 * RANDOM_PER_MS,
                };
                assert_eq!(n as u64, a.sent());
                assert!(
                    n.abs_diff(want) <= 1,
                    "{kind:?}: {n} frames, {want} expected"
                );
            }
        }
    }
}
