//! `mdlg play`: a trajectory through [`mdlg_master::Master`] over a frame
//! link, at the joints' 1 kHz tick. The link is either the emulated bus
//! with six `joint-sim` joints ([`EmulatedJoints`], what CI runs) or a real
//! CAN-FD interface (`socketcan::CanLink`, feature `socketcan`, Linux);
//! the loop ([`play`]) is the same for both, so the code that only runs on
//! a real bus is the few lines of its [`FrameLink`].

use bus_sim::{Bus, BusConfig, NodeConfig, NodeId, Phy};
use joint_sim::{Config as JointConfig, Feedback, Interpreter};
use mdlg_master::{Event, Master, Stats};
use mdlg_wire::msg::{self, Message, Status};
use mdlg_wire::FdFrame;

/// Where the master's frames go and the joints' come from.
pub trait FrameLink {
    /// Puts `frame` on the bus at `now_ns`; `false` if the link cannot take
    /// it now (the master keeps it for the next tick).
    fn send(&mut self, now_ns: u64, frame: &FdFrame, deadline_ns: Option<u64>) -> bool;
    /// The next frame received by `now_ns`, with its arrival instant.
    fn recv(&mut self, now_ns: u64) -> Option<(u64, FdFrame)>;
    /// Brings the link to `now_ns` (the emulation runs its bus and joints;
    /// a real bus runs by itself).
    fn advance(&mut self, _now_ns: u64) {}
}

/// What a play run saw.
#[derive(Debug, Clone, Default)]
pub struct PlayOutcome {
    /// Each joint's last status frame.
    pub status: Vec<Option<Status>>,
    /// The master's events with the instant they were handed out \[ns\].
    pub events: Vec<(u64, Event)>,
    /// The master's counters.
    pub stats: Stats,
    /// Each joint's acknowledgement (full sequence number) at the end.
    pub acked: Vec<u16>,
    /// Frames the master refused (not a status, bad bytes, …).
    pub refused: u64,
    /// Whether the run ended by itself (all played, or stopped) rather
    /// than by the timeout.
    pub done: bool,
}

/// Runs `master` over `link` until the move is played or has stopped, or
/// `timeout_ns` passes. `clock` returns the time of each tick on the
/// master's clock \[ns\] (it sleeps until the next tick on a real bus);
/// `on_event` sees each event as it happens.
pub fn play(
    master: &mut Master,
    link: &mut impl FrameLink,
    mut clock: impl FnMut() -> u64,
    timeout_ns: u64,
    mut on_event: impl FnMut(u64, &Event),
) -> PlayOutcome {
    let mut out = PlayOutcome::default();
    let transmit = |m: &mut Master, link: &mut _, now| {
        while let Some(tx) = m.poll_transmit(now) {
            if !FrameLink::send(link, tx.at_ns.max(now), &tx.frame, tx.deadline_ns) {
                m.requeue(tx);
                break;
            }
        }
    };
    loop {
        let now = clock();
        transmit(master, link, now);
        link.advance(now);
        let trailer = if master.is_secure() {
            mdlg_secure::TRAILER
        } else {
            0
        };
        while let Some((at, f)) = link.recv(now) {
            if let Ok(Message::Status(s)) = msg::decode_with(&f, trailer) {
                let j = usize::from(s.joint);
                if out.status.len() <= j {
                    out.status.resize(j + 1, None);
                }
                out.status[j] = Some(s);
            }
            if master.on_frame(at, &f).is_err() {
                out.refused += 1;
            }
        }
        master.handle_timeout(now);
        transmit(master, link, now);
        while let Some(e) = master.poll_event() {
            on_event(now, &e);
            out.done |= matches!(e, Event::AllPlayed { .. } | Event::StopCompleted { .. });
            out.events.push((now, e));
        }
        if out.done || now >= timeout_ns {
            break;
        }
    }
    out.stats = *master.stats();
    out.acked = master.acknowledged().to_vec();
    out
}

/// The emulated bus (`bus-sim`, no faults) with one `joint-sim` joint per
/// stream joint, each ticking at 1 kHz with perfect tracking.
pub struct EmulatedJoints {
    bus: Bus,
    master: NodeId,
    joints: Vec<(NodeId, Interpreter<64>)>,
    last_tick_ns: Option<u64>,
}

impl EmulatedJoints {
    /// `n` joints on a bus of `phy`.
    pub fn new(n: usize, phy: Phy) -> Self {
        let mut bus = Bus::new(BusConfig {
            phy,
            ..BusConfig::default()
        });
        let mut mc = NodeConfig::new("master");
        mc.tx_depth = 1024;
        let master = bus.add_node(mc);
        let joints = (0..n)
            .map(|j| {
                let node = bus.add_node(NodeConfig::new(format!("joint {}", j + 1)));
                let ip = Interpreter::new(JointConfig {
                    joint: j as u8,
                    ..JointConfig::default()
                });
                (node, ip)
            })
            .collect();
        Self {
            bus,
            master,
            joints,
            last_tick_ns: None,
        }
    }

    /// Puts every joint in the secured mode with `key`, each having held
    /// sessions up to `session_floor` before.
    pub fn secure(&mut self, key: mdlg_secure::Key, session_floor: u32) {
        for (_, ip) in &mut self.joints {
            ip.secure(key, session_floor);
        }
    }

    /// The joints.
    pub fn joints(&self) -> impl Iterator<Item = &Interpreter<64>> {
        self.joints.iter().map(|(_, ip)| ip)
    }
}

impl FrameLink for EmulatedJoints {
    fn send(&mut self, now_ns: u64, frame: &FdFrame, deadline_ns: Option<u64>) -> bool {
        let at = now_ns.max(self.bus.now_ns());
        self.bus.send(self.master, *frame, at, deadline_ns).is_ok()
    }

    fn recv(&mut self, now_ns: u64) -> Option<(u64, FdFrame)> {
        self.bus
            .recv(self.master, now_ns)
            .map(|d| (d.at_ns, d.frame))
    }

    fn advance(&mut self, now_ns: u64) {
        self.bus.poll(now_ns);
        if self.last_tick_ns.is_some_and(|t| t >= now_ns) {
            return;
        }
        self.last_tick_ns = Some(now_ns);
        for (node, ip) in &mut self.joints {
            while let Some(d) = self.bus.recv(*node, now_ns) {
                let _ = ip.on_frame(&d.frame, d.at_ns);
            }
            let fb = Feedback {
                position: ip.reference().p,
                ..Feedback::default()
            };
            if let Some(s) = ip.tick(now_ns, Some(fb)).status {
                let _ = self.bus.send(*node, s, now_ns, None);
            }
        }
    }
}

/// A real CAN-FD interface through Linux SocketCAN.
#[cfg(feature = "socketcan")]
pub mod socketcan {
    use super::FrameLink;
    use bus_sim::socketcan::Port;
    use mdlg_wire::FdFrame;

    /// The master's side of a SocketCAN interface (`can0`).
    pub struct CanLink {
        port: Port,
        /// Receive or send errors other than a full queue.
        pub errors: u64,
    }

    impl CanLink {
        /// Opens `iface`.
        pub fn open(iface: &str) -> Result<Self, bus_sim::socketcan::PortError> {
            Ok(Self {
                port: Port::open(iface)?,
                errors: 0,
            })
        }
    }

    impl FrameLink for CanLink {
        fn send(&mut self, _now_ns: u64, frame: &FdFrame, _deadline_ns: Option<u64>) -> bool {
            match self.port.send(frame) {
                Ok(()) => true,
                Err(_) => {
                    self.errors += 1;
                    false
                }
            }
        }

        fn recv(&mut self, now_ns: u64) -> Option<(u64, FdFrame)> {
            loop {
                match self.port.try_recv() {
                    Ok(Some(f)) => return Some((now_ns, f)),
                    Ok(None) => return None,
                    // A frame MDLg does not use (extended id, remote):
                    // counted, skipped.
                    Err(bus_sim::socketcan::PortError::Unsupported(_)) => self.errors += 1,
                    Err(_) => {
                        self.errors += 1;
                        return None;
                    }
                }
            }
        }
    }
}
