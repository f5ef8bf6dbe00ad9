//! Each transport method's master, a file per method: what it sends, when,
//! and the joint side that plays it. The MDLg master is `mdlg_master`'s
//! library ([`mdlg`]); the baselines' masters are fixed lists of frames
//! planned up front ([`Plan`]).
//!
//! Identifiers outside MDLg's own set are the baselines' and are documented
//! here, not in the wire format: 0x180 set-points, 0x181 PVT records, 0x182
//! the paper method's numbers (its atoms use MDLg's setup transfer, 0x080).

pub(crate) mod csp;
pub(crate) mod mdlg;
pub(crate) mod paper;
pub(crate) mod pvt;

use std::sync::Arc;

use bus_sim::Phy;
use joint_sim::{Feedback, Interpreter, Mode};
use mdlg_core::paper::PaperEncoding;
use mdlg_core::poly::State;
use mdlg_core::Trajectory;
use mdlg_wire::msg::{self, Command, Message};
use mdlg_wire::FdFrame;

use super::{Knot, KnotPlayer, DT, LEAD_S};
use mdlg_baselines::pvt::{PvtRecord, PVT_P_UNIT};

pub(crate) const DT_NS: u64 = 1_000_000;
/// Stream time 0 of every method on the bus clock \[ns\].
pub(crate) const BASE_START_NS: u64 = 100 * DT_NS;
pub(crate) const LEAD_NS: u64 = (LEAD_S * 1e9) as u64;
/// Set-point unit \[rad\]: 10 nrad, as PVT positions.
const SP_UNIT: f64 = PVT_P_UNIT;
pub(crate) const ID_SETPOINT: u16 = 0x180;
pub(crate) const ID_PVT: u16 = 0x181;
pub(crate) use mdlg_baselines::ID_PAPER_REALTIME as ID_PAPER;

/// A frame a baseline's master sends.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Planned {
    pub(crate) at_ns: u64,
    pub(crate) frame: FdFrame,
    pub(crate) deadline_ns: Option<u64>,
    pub(crate) setup: bool,
}

/// A baseline's frames, in sending order, and its joints.
pub(crate) struct Plan {
    pub(crate) frames: Vec<Planned>,
    pub(crate) numbers: u64,
    pub(crate) start_ns: u64,
    pub(crate) sides: Vec<Side>,
}

impl Plan {
    /// Frames sorted by instant (ties keep their planning order).
    fn sorted(mut frames: Vec<Planned>, numbers: u64, start_ns: u64, sides: Vec<Side>) -> Self {
        frames.sort_by_key(|p| p.at_ns);
        Self {
            frames,
            numbers,
            start_ns,
            sides,
        }
    }
}

/// Instant of stream time `t` \[s\] for a stream starting at `start` \[ns\].
pub(crate) fn at(start: u64, t: f64) -> u64 {
    start + (t * 1e9).round() as u64
}

/// Time on the bus of `f` (200 µs where the bus cannot carry it: such a
/// plan is refused before it runs).
pub(crate) fn frame_ns(phy: Phy, f: &FdFrame) -> u64 {
    phy.frame_ns(f).unwrap_or(200_000)
}

/// Plans `f`, needed at `needed`, `early` ns ahead of need at the soonest
/// and after the frame before it (`slot`: when the bus is free of it).
pub(crate) fn push_ahead(
    frames: &mut Vec<Planned>,
    slot: &mut u64,
    phy: Phy,
    f: FdFrame,
    needed: u64,
    early: u64,
) {
    let send = needed.saturating_sub(early).max(*slot);
    *slot = send + frame_ns(phy, &f);
    frames.push(Planned {
        at_ns: send,
        frame: f,
        deadline_ns: Some(needed),
        setup: false,
    });
}

/// `End` right after the last planned frame, and six knot-playing joints:
/// the tail of a knot method's plan.
pub(crate) fn knot_tail(
    frames: &mut Vec<Planned>,
    sides: &mut Vec<Side>,
    pvt: bool,
    period: f64,
    start_ns: u64,
) {
    let last = frames.last().map_or(0, |p| p.at_ns);
    frames.push(Planned {
        at_ns: last,
        frame: control(Command::End, (last / 1000) as u32),
        deadline_ns: None,
        setup: false,
    });
    for _ in 0..6 {
        sides.push(Side::Knots {
            player: KnotPlayer::default(),
            pvt,
            next_t: 0.0,
            period,
            start_ns,
        });
    }
}

pub(crate) fn control(cmd: Command, at_us: u32) -> FdFrame {
    msg::encode(&Message::Control { cmd, at_us }).expect("8 bytes")
}

pub(crate) fn q_at(traj: &Trajectory, k: usize) -> [f64; 6] {
    core::array::from_fn(|j| {
        if j < traj.joints() {
            traj.joint(j)[k.min(traj.len() - 1)]
        } else {
            0.0
        }
    })
}

pub(crate) fn setpoint_frame(q: &[f64; 6]) -> FdFrame {
    let mut d = [0u8; 24];
    for j in 0..6 {
        let z = (q[j] / SP_UNIT)
            .round()
            .clamp(i32::MIN as f64, i32::MAX as f64) as i32;
        d[4 * j..4 * j + 4].copy_from_slice(&z.to_le_bytes());
    }
    FdFrame::new(ID_SETPOINT, &d).expect("24 bytes")
}

pub(crate) fn pvt_frame(q: &[f64; 6], v: &[f64; 6], dur_ms: u8) -> FdFrame {
    let mut d = [0u8; 48];
    for j in 0..6 {
        d[8 * j..8 * j + 8].copy_from_slice(&PvtRecord::saturating(q[j], v[j], dur_ms).bytes());
    }
    FdFrame::new(ID_PVT, &d).expect("48 bytes")
}

/// A joint's side of a method.
pub(crate) enum Side {
    Mdlg(Box<Interpreter<64>>),
    Knots {
        player: KnotPlayer,
        pvt: bool,
        next_t: f64,
        period: f64,
        /// Stream start on the bus clock \[ns\]: a set-point's cycle is read
        /// from its arrival, as a CSP drive reads it from the SYNC cycle.
        start_ns: u64,
    },
    Paper {
        enc: Arc<PaperEncoding>,
        joint: usize,
        /// Stream time up to which the frames have arrived \[s\].
        covered: f64,
        /// Frame coverage: (seq → stream time it makes playable).
        coverage: Arc<Vec<f64>>,
        setup_needed: u64,
        setup_got: u64,
        got: Vec<bool>,
        last: State,
        underruns: u64,
    },
}

impl Side {
    pub(crate) fn on_frame(&mut self, f: &FdFrame, now_ns: u64, joint: usize) -> bool {
        match self {
            // Taken: accepted, and not another joint's status (which a
            // joint ignores).
            // In the secured mode, also new to it: a repetition of the
            // session's announcement is accepted and changes nothing.
            Side::Mdlg(ip) => {
                let before = ip.auth_stats().map(|a| a.accepted);
                let ok = ip.on_frame(f, now_ns).is_ok();
                let fresh = before.is_none_or(|b| ip.auth_stats().is_some_and(|a| a.accepted > b));
                ok && fresh && !(msg::ID_STATUS..msg::ID_STATUS + 16).contains(&f.id())
            }
            Side::Knots {
                player,
                pvt,
                next_t,
                period,
                start_ns,
            } => {
                let d = f.data();
                match (f.id(), *pvt) {
                    (ID_SETPOINT, false) if d.len() == 24 => {
                        let z = i32::from_le_bytes(d[4 * joint..4 * joint + 4].try_into().unwrap());
                        if now_ns >= *start_ns {
                            // Sent three cycles ahead of its knot.
                            let cycles = ((now_ns - *start_ns) as f64 * 1e-9 / *period).floor();
                            *next_t = (cycles + 3.0) * *period;
                        }
                        player.push(Knot {
                            t: *next_t,
                            p: f64::from(z) * SP_UNIT,
                            v: None,
                        });
                        *next_t += *period;
                        true
                    }
                    (ID_PVT, true) if d.len() == 48 => {
                        let Some(r) = PvtRecord::from_bytes(&d[8 * joint..8 * joint + 8], true)
                        else {
                            return false;
                        };
                        let (p, v) = r.values();
                        player.push(Knot {
                            t: *next_t,
                            p,
                            v: Some(v),
                        });
                        *next_t += f64::from(r.dt_ms) * 1e-3;
                        true
                    }
                    (msg::ID_CONTROL, _) => {
                        if let Ok(Message::Control {
                            cmd: Command::End, ..
                        }) = msg::decode(f)
                        {
                            player.complete = true;
                        }
                        true
                    }
                    _ => false,
                }
            }
            Side::Paper {
                covered,
                coverage,
                setup_got,
                setup_needed,
                got,
                ..
            } => {
                match f.id() {
                    mdlg_wire::setup::ID_SETUP => *setup_got += 1,
                    ID_PAPER => {
                        // Too short for a sequence number: not one of its
                        // frames.
                        if f.data().len() < 2 {
                            return false;
                        }
                        let seq = usize::from(u16::from_le_bytes([f.data()[0], f.data()[1]]));
                        if seq < got.len() {
                            got[seq] = true;
                        }
                        // Playable up to the first frame not yet received.
                        let first_missing = got.iter().position(|g| !g).unwrap_or(got.len());
                        *covered = coverage
                            .get(first_missing)
                            .copied()
                            .unwrap_or(f64::INFINITY);
                    }
                    _ => return false,
                }
                let _ = setup_needed;
                true
            }
        }
    }

    /// Reference at stream time `ts` (local time `now_ns`).
    pub(super) fn tick(&mut self, now_ns: u64, ts: f64, fb: Feedback, hold: &State) -> SideTick {
        match self {
            Side::Mdlg(ip) => {
                let t = ip.tick(now_ns, Some(fb));
                SideTick {
                    reference: t.reference,
                    stopping: matches!(t.mode, Mode::Stopping | Mode::Stopped),
                    underruns: 0,
                    status: t.status,
                }
            }
            Side::Knots { player, .. } => SideTick {
                reference: player.eval(ts).unwrap_or(*hold),
                stopping: false,
                underruns: player.underruns,
                status: None,
            },
            Side::Paper {
                enc,
                joint,
                covered,
                setup_got,
                setup_needed,
                last,
                underruns,
                ..
            } => {
                let tt = ts.max(0.0);
                if *setup_got >= *setup_needed && tt < *covered {
                    let pj = &enc.joints[*joint];
                    let p = |t: f64| pj.eval(enc.t0, t);
                    let h = DT;
                    let (pm, p0, pp) = (p(tt - h), p(tt), p(tt + h));
                    *last = State {
                        p: p0,
                        v: (pp - pm) / (2.0 * h),
                        a: (pp - 2.0 * p0 + pm) / (h * h),
                    };
                } else if ts >= 0.0 {
                    *underruns += 1;
                    last.v = 0.0;
                    last.a = 0.0;
                } else {
                    *last = *hold;
                }
                SideTick {
                    reference: *last,
                    stopping: false,
                    underruns: *underruns,
                    status: None,
                }
            }
        }
    }
}

/// What a joint's side hands back each tick.
pub(super) struct SideTick {
    /// The reference the drive follows.
    pub reference: State,
    /// The joint is stopping or stopped (MDLg's path stop).
    pub stopping: bool,
    /// Ticks so far that found a knot missing (baselines).
    pub underruns: u64,
    /// A status frame to send.
    pub status: Option<FdFrame>,
}
