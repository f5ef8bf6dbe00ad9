//! The paper's experiment end to end, for any transport method: the master
//! turns a joint trajectory into frames, `bus-sim` carries them (with the
//! joints' status frames sharing the bus), six joints rebuild their
//! references and drive `joint-sim` motor models, and `arm-sim` moves the
//! arm (its articulated-body dynamics, or Rapier's multibody with
//! [`Setup::physics`]); the tool path is read from the arm's link poses.
//!
//! This module keeps the wiring (bus, drives, physics, metrics); each
//! method's master and joint side is a file of its own in `methods/`:
//! - `mdlg`: the default encoder through [`mdlg_master::Master`] (segment
//!   frames 0x100, `Start`/`End` 0x010, time syncs 0x020); joints run
//!   `joint-sim`'s interpreter.
//! - `paper`: the published method; atoms as a setup transfer (0x080), α
//!   and β in 64-byte frames (0x182).
//! - `csp-1khz`, `stream-25ms`: set-points (0x180) every 1 ms / 25 ms.
//! - `pvt`: PVT records (0x181), knots common to all joints.

pub mod faults;
mod knots;
mod methods;
pub mod output;

use std::sync::Arc;

use arm_sim::{Arm, ArmConfig, Chain, Circle, Engine};
use bus_sim::{AttackKind, Attacker, Bus, BusConfig, NodeConfig, NodeId, Phy};
use joint_sim::motor::{Axis, DriveParams, IRB4600_LOAD_INERTIA};
use joint_sim::Feedback;
use mdlg_baselines::tally::ErrorStats;
use mdlg_core::poly::State;
use mdlg_core::Trajectory;
use mdlg_master::{Master, TxKind};
use mdlg_wire::msg::{self, Fault, Message};
use mdlg_wire::timing::exact_bits;
use mdlg_wire::FdFrame;
use serde::Serialize;

use methods::{q_at, Plan, Planned, Side, DT_NS, ID_PAPER, ID_PVT, ID_SETPOINT};

pub use faults::{FaultSpec, FaultSpecError};
pub use knots::{Knot, KnotPlayer};

/// Earliest a segment frame is sent before it is needed \[s\].
pub const LEAD_S: f64 = 0.3;
/// Servo tick and physics step \[s\].
pub const DT: f64 = 1e-3;
/// Status period of every joint \[s\].
pub const STATUS_PERIOD_S: f64 = 0.01;

/// A transport method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Method {
    /// The default MDLg encoder.
    Mdlg,
    /// The paper's method as published.
    Paper,
    /// Cyclic synchronous position at 1 kHz.
    Csp1k,
    /// Set-point streaming at 25 ms.
    Stream25,
    /// PVT records.
    Pvt,
}

impl Method {
    /// All methods, in report order.
    pub const ALL: [Method; 5] = [
        Method::Mdlg,
        Method::Paper,
        Method::Csp1k,
        Method::Stream25,
        Method::Pvt,
    ];

    /// The report name.
    pub fn name(self) -> &'static str {
        match self {
            Method::Mdlg => "mdlg",
            Method::Paper => "paper",
            Method::Csp1k => "csp-1khz",
            Method::Stream25 => "stream-25ms",
            Method::Pvt => "pvt",
        }
    }

    /// Parses a report name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == s)
    }
}

/// What the tool should have done.
#[derive(Debug, Clone)]
pub enum Ideal {
    /// The circle: path error is the distance to the circle.
    Circle(Circle),
    /// Any trajectory: path error is the distance to the forward
    /// kinematics of the reference at the same instant.
    Reference,
}

/// One experiment's inputs.
#[derive(Debug, Clone)]
pub struct Setup {
    /// Variant name (`40-255` or `60-205`).
    pub variant: String,
    /// The arm.
    pub chain: Chain,
    /// The joint trajectory, sampled every [`DT`] from t = 0.
    pub traj: Arc<Trajectory>,
    /// The ideal tool path.
    pub ideal: Ideal,
    /// Bus bit rates.
    pub phy: Phy,
    /// Encoder tolerance \[rad\] (MDLg, PVT).
    pub tol: f64,
    /// Fault seed.
    pub seed: u64,
    /// Keep every bus frame (for candump / MCAP).
    pub record: bool,
    /// Injected faults.
    pub faults: FaultSpec,
    /// MDLg in the secured mode (`mdlg-secure`): the master and joints hold
    /// [`ARM_KEY`]; the baselines have no secured mode.
    pub secure: bool,
    /// Attacker nodes on the bus, one per kind.
    pub attacks: Vec<AttackKind>,
    /// What steps the arm (default: the articulated-body engine).
    pub physics: Engine,
}

impl Setup {
    /// The circle `circle` on `chain` (variant name `variant`) at tolerance
    /// `tol` on a 1 / 5 Mbit/s bus, seeded by `seed`: no recording, no
    /// faults, no secured mode, no attackers, the default physics (set those
    /// fields after).
    pub fn circle(
        variant: &str,
        chain: Chain,
        circle: Circle,
        tol: f64,
        seed: u64,
    ) -> anyhow::Result<Self> {
        let traj = circle_trajectory(&chain, &circle)?;
        Ok(Self {
            variant: variant.into(),
            chain,
            traj: Arc::new(traj),
            ideal: Ideal::Circle(circle),
            phy: Phy::FD_1_5,
            tol,
            seed,
            record: false,
            faults: FaultSpec::default(),
            secure: false,
            attacks: Vec::new(),
            physics: Engine::default(),
        })
    }
}

/// The key the simulated arm's master and joints are provisioned with (a
/// real arm's comes from its commissioning: `docs/security.md`).
pub const ARM_KEY: mdlg_secure::Key = mdlg_secure::Key(*b"mdlg-circle-key!");
/// The session of the simulated run; the joints accepted session
/// `SESSION - 1` before (yesterday's program, which a replay attacker
/// recorded).
pub const SESSION: u32 = 2;

/// One method's row of the report.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct MethodReport {
    /// Method name.
    pub name: String,
    /// Numbers transmitted (coefficients, set-point values, record fields).
    pub numbers: u64,
    /// Payload bytes of the trajectory frames (control and sync included,
    /// setup and status excluded).
    pub payload_bytes: u64,
    /// Trajectory frames.
    pub frames: u64,
    /// Exact wire bits of the trajectory frames.
    pub wire_bits: u64,
    /// Mean bus load over the run, status frames included [%].
    pub bus_load_pct: f64,
    /// Payload bytes sent before motion (alphabets).
    pub setup_bytes: u64,
    /// Largest |q_ref − q| over joints and ticks of the motion \[rad\].
    pub ref_err_max_rad: f64,
    /// RMS of the same \[rad\].
    pub ref_err_rms_rad: f64,
    /// Largest tool-path error of the simulated arm \[mm\].
    pub tcp_err_max_mm: f64,
    /// RMS tool-path error \[mm\].
    pub tcp_err_rms_mm: f64,
    /// Frames that came off the bus after their deadline.
    pub deadline_misses: u64,
    /// Joints that stopped on a fault.
    pub stops: u64,
    /// Trajectory frames never played (lost, refused or late).
    pub segments_lost: u64,
    /// Largest jump of any joint reference between ticks: the distance of
    /// each reference position from the previous tick's position, velocity
    /// and acceleration carried forward one tick (what a smooth reference
    /// does to within jerk·dt³/6) \[rad\].
    pub max_ref_step_rad: f64,
    /// Ticks at which a baseline joint found the knot it needed missing
    /// (worst joint).
    pub underrun_ticks: u64,
    /// Largest difference between a joint's synchronised stream time and
    /// the true one during the motion \[µs\] (MDLg joints; 0 for the others,
    /// which are given the true time).
    pub clock_err_max_us: f64,
    /// Segment frames the master sent again (acknowledgement timeouts).
    pub retransmissions: u64,
    /// Stream time at which the first joint began a stop \[s\] (none: null).
    pub stop_time_s: Option<f64>,
    /// Time between the first and the last joint beginning their stops \[ms\].
    pub stop_spread_ms: f64,
    /// The method ran in the secured mode.
    pub secure: bool,
    /// The attacks on the bus, comma-separated ("" for none).
    pub attack: String,
    /// Frames the attackers sent (the attempts).
    pub attack_frames: u64,
    /// Attacker frames (forged or random) that a joint or the master took.
    pub forged_accepted: u64,
    /// Replayed frames that a joint or the master took.
    pub replayed_accepted: u64,
    /// Frames the secured mode refused (joints and master).
    pub auth_rejected: u64,
}

/// Time series of one run, for plots and MCAP.
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// Stream time of each tick \[s\].
    pub t: Vec<f64>,
    /// Reference per tick.
    pub q_ref: Vec<[f64; 6]>,
    /// Arm joint positions per tick.
    pub q: Vec<[f64; 6]>,
    /// Tool (flange) position per tick \[m\].
    pub tool: Vec<[f64; 3]>,
    /// Tool-path error per tick \[m\].
    pub path_err: Vec<f64>,
    /// Link poses (base … link_6) every 10 ticks: (stream time, poses).
    pub links: Vec<(f64, [nalgebra::Isometry3<f64>; 7])>,
}

/// One method's run.
#[derive(Debug)]
pub struct MethodRun {
    /// Report row.
    pub report: MethodReport,
    /// Series.
    pub series: Series,
    /// The bus after the run (records, metrics).
    pub bus: Bus,
    /// Stream start on the bus clock \[ns\].
    pub start_ns: u64,
}

/// Trajectory frames a master got onto the bus.
#[derive(Debug, Default)]
struct TrajStats {
    frames: u64,
    payload_bytes: u64,
    wire_bits: u64,
    setup_bytes: u64,
}

impl TrajStats {
    fn count(&mut self, f: &FdFrame) {
        self.frames += 1;
        self.payload_bytes += f.data().len() as u64;
        self.wire_bits += u64::from(exact_bits(f).total());
    }
}

/// The master side of a run: MDLg's library master, or a baseline's frames
/// planned up front.
enum Sender {
    Master(Box<Master>),
    Fixed {
        frames: Vec<Planned>,
        next: usize,
        pending: std::collections::VecDeque<Planned>,
    },
}

impl Sender {
    /// Hands every frame due by `now` to the bus (a refused frame waits for
    /// the next tick).
    fn transmit(&mut self, bus: &mut Bus, node: NodeId, now: u64, stats: &mut TrajStats) {
        match self {
            Sender::Master(m) => {
                while let Some(tx) = m.poll_transmit(now) {
                    let at = tx.at_ns.max(bus.now_ns());
                    if bus.send(node, tx.frame, at, tx.deadline_ns).is_err() {
                        m.requeue(tx);
                        break;
                    }
                    // Halts are the stop's, not the trajectory's, traffic.
                    if !matches!(
                        tx.kind,
                        TxKind::Halt | TxKind::EmergencyStop | TxKind::Resume
                    ) {
                        stats.count(&tx.frame);
                    }
                }
            }
            Sender::Fixed {
                frames,
                next,
                pending,
            } => {
                while *next < frames.len() && frames[*next].at_ns <= now {
                    pending.push_back(frames[*next]);
                    *next += 1;
                }
                while let Some(p) = pending.front().copied() {
                    let at = p.at_ns.max(bus.now_ns());
                    if bus.send(node, p.frame, at, p.deadline_ns).is_err() {
                        break;
                    }
                    pending.pop_front();
                    if p.setup {
                        stats.setup_bytes += p.frame.data().len() as u64;
                    } else {
                        stats.count(&p.frame);
                    }
                }
            }
        }
    }
}

fn path_error(setup: &Setup, ts: f64, p: &nalgebra::Vector3<f64>) -> f64 {
    match &setup.ideal {
        Ideal::Circle(c) => {
            let r = ((p.x - c.centre.x).powi(2) + (p.y - c.centre.y).powi(2)).sqrt();
            ((r - c.radius).powi(2) + (p.z - c.centre.z).powi(2)).sqrt()
        }
        Ideal::Reference => {
            let k = ((ts / DT).round() as usize).min(setup.traj.len() - 1);
            let q = q_at(&setup.traj, k);
            (setup.chain.flange(&q).translation.vector - p).norm()
        }
    }
}

/// What a run measures at each tick of the motion.
#[derive(Debug, Default)]
struct Motion {
    ref_err: ErrorStats,
    tcp_err: ErrorStats,
    /// Largest jump of a reference against its state a tick before,
    /// carried forward \[rad\].
    max_step: f64,
    prev_ref: Option<[State; 6]>,
    series: Series,
}

impl Motion {
    /// One tick at stream time `ts`: the joints' references (positions
    /// `qref`, states `refs`), the arm's joints `q` and link poses.
    fn record(
        &mut self,
        setup: &Setup,
        ts: f64,
        qref: &[f64; 6],
        refs: &[State; 6],
        q: &[f64; 6],
        poses: &[nalgebra::Isometry3<f64>; 7],
    ) {
        let traj = &setup.traj;
        let ki = ((ts / DT).round() as usize).min(traj.len() - 1);
        let ideal = q_at(traj, ki);
        for j in 0..traj.joints().min(6) {
            self.ref_err.add((qref[j] - ideal[j]).abs());
        }
        if let Some(pr) = self.prev_ref {
            for j in 0..traj.joints().min(6) {
                let p: State = pr[j];
                let carried = p.p + p.v * DT + 0.5 * p.a * DT * DT;
                self.max_step = self.max_step.max((refs[j].p - carried).abs());
            }
        }
        self.prev_ref = Some(*refs);
        let tool = (poses[6] * setup.chain.flange).translation.vector;
        let pe = path_error(setup, ts, &tool);
        self.tcp_err.add(pe);
        let series = &mut self.series;
        series.t.push(ts);
        series.q_ref.push(*qref);
        series.q.push(*q);
        series.tool.push([tool.x, tool.y, tool.z]);
        series.path_err.push(pe);
        if ki % 10 == 0 {
            series.links.push((ts, *poses));
        }
    }
}

/// Time between the first and the last of the instants given \[ms\] (0
/// for none).
fn spread_ms(at_s: &[Option<f64>]) -> f64 {
    let v: Vec<f64> = at_s.iter().flatten().copied().collect();
    if v.is_empty() {
        0.0
    } else {
        (v.iter().copied().fold(f64::MIN, f64::max) - v.iter().copied().fold(f64::MAX, f64::min))
            * 1e3
    }
}

/// A baseline drive's status frame (its bus traffic; nobody reads it).
fn baseline_status(j: usize, pos: f64, reference: f64) -> anyhow::Result<FdFrame> {
    let s = msg::Status {
        joint: j as u8,
        fault: Fault::None,
        buffer: 0,
        next_seq: 0,
        started: false,
        ended: false,
        position_urad: (pos * 1e6) as i32,
        following_error_nrad: ((reference - pos) * 1e9).clamp(-2e9, 2e9) as i32,
        auth_rejected: 0,
    };
    Ok(msg::encode(&Message::Status(s))?)
}

/// The bus of a run: the master, six joints and the attackers, with the
/// run's faults.
fn build_bus(setup: &Setup, start_ns: u64) -> (Bus, NodeId, Vec<NodeId>, Vec<NodeId>) {
    let mut bus = Bus::new(BusConfig {
        phy: setup.phy,
        seed: setup.seed,
        record: setup.record,
        ..BusConfig::default()
    });
    let fs = &setup.faults;
    let node_faults = |j: Option<usize>| bus_sim::NodeFaults {
        rx_loss: fs.loss,
        bit_error_rate: fs.biterr,
        spike: fs.spike.map(|(d, p)| bus_sim::Spike {
            probability: p,
            extra_ns: (d * 1e9) as u64,
        }),
        bus_off_at: match (j, fs.busoff) {
            (Some(j), Some((b, t))) if b == j => vec![start_ns + (t * 1e9) as u64],
            _ => vec![],
        },
        ..bus_sim::NodeFaults::default()
    };
    let mut mc = NodeConfig::new("master");
    mc.tx_depth = 1024;
    mc.rx_depth = 1024;
    mc.faults = node_faults(None);
    let master = bus.add_node(mc);
    let joints: Vec<NodeId> = (0..6)
        .map(|j| {
            let mut c = NodeConfig::new(format!("joint {}", j + 1));
            c.rx_depth = 256;
            c.faults = node_faults(Some(j));
            bus.add_node(c)
        })
        .collect();
    let attackers = setup
        .attacks
        .iter()
        .map(|&k| {
            let mut c = NodeConfig::new(format!("attacker {}", k.name()));
            c.tx_depth = 64;
            c.rx_depth = 1024;
            bus.add_node(c)
        })
        .collect();
    (bus, master, joints, attackers)
}

/// A method ready to run: its master side, what it sends per joint
/// (numbers), the stream's start on the bus clock and the joints' sides.
struct Launch {
    sender: Sender,
    numbers: u64,
    start_ns: u64,
    sides: Vec<Side>,
}

/// Plans `method`: MDLg's library master, or a baseline's frames (which
/// must fit the bus).
fn launch(setup: &Setup, method: Method) -> anyhow::Result<Launch> {
    if method == Method::Mdlg {
        let (m, numbers, sides) = methods::mdlg::plan(setup)?;
        return Ok(Launch {
            sender: Sender::Master(Box::new(m)),
            numbers,
            start_ns: methods::BASE_START_NS,
            sides,
        });
    }
    let p = match method {
        Method::Paper => methods::paper::plan(setup)?,
        Method::Pvt => methods::pvt::plan(setup)?,
        _ => methods::csp::plan(setup, method)?,
    };
    let max = setup.phy.max_payload();
    if let Some(f) = p.frames.iter().find(|f| f.frame.data().len() > max) {
        anyhow::bail!(
            "method {}: its {}-byte frames do not fit this bus ({} bytes at most)",
            method.name(),
            f.frame.data().len(),
            max
        );
    }
    let Plan {
        frames,
        numbers,
        start_ns,
        sides,
    } = p;
    Ok(Launch {
        sender: Sender::Fixed {
            frames,
            next: 0,
            pending: Default::default(),
        },
        numbers,
        start_ns,
        sides,
    })
}

/// Frames that carry trajectory (not control, sync or status).
fn carries(id: u16) -> bool {
    matches!(id, msg::ID_SEGMENTS | ID_SETPOINT | ID_PVT | ID_PAPER)
}

/// The joints' local clocks: joint `j` runs at `1 + drift_j`. Only MDLg
/// joints run on their own (drifting) clocks; the baselines' drives are
/// slaved to the bus cycle, as CSP drives are to the SYNC frame.
struct Clocks<'a> {
    faults: &'a FaultSpec,
}

impl Clocks<'_> {
    fn local(&self, j: usize, t: u64) -> u64 {
        let d = self.faults.drift_of(j) * 1e-6;
        (t as f64 * (1.0 + d)).round() as u64
    }

    /// The time joint `j` (on `side`) sees at bus time `t`.
    fn seen(&self, side: &Side, j: usize, t: u64) -> u64 {
        if matches!(side, Side::Mdlg(_)) {
            self.local(j, t)
        } else {
            t
        }
    }
}

/// The drives and the arm: six axes on the simulated arm, with the
/// reference each joint last played.
struct Plant {
    axes: [Axis; 6],
    arm: Arm,
    holds: [State; 6],
}

impl Plant {
    fn new(setup: &Setup) -> Self {
        let params: [DriveParams; 6] =
            core::array::from_fn(|j| DriveParams::irb4600(j, IRB4600_LOAD_INERTIA[j]));
        let q0 = q_at(&setup.traj, 0);
        let arm = Arm::new(
            &setup.chain,
            &q0,
            ArmConfig {
                dt: DT,
                armature: core::array::from_fn(|j| params[j].reflected_inertia()),
                engine: setup.physics,
                ..ArmConfig::default()
            },
        );
        Self {
            axes: core::array::from_fn(|j| Axis::new(params[j], IRB4600_LOAD_INERTIA[j])),
            arm,
            holds: core::array::from_fn(|j| State {
                p: q0[j],
                v: 0.0,
                a: 0.0,
            }),
        }
    }
}

/// What a run counts as it goes.
#[derive(Default)]
struct Tally {
    motion: Motion,
    stats: TrajStats,
    clock_err_us: f64,
    stopped: [bool; 6],
    /// Baseline ticks that found a knot missing.
    underruns: [u64; 6],
    /// Trajectory-bearing frames each joint accepted.
    accepted: [u64; 6],
    stop_start: [Option<f64>; 6],
    forged_accepted: u64,
    replayed_accepted: u64,
}

/// One run's fixed parts: the bus, its nodes, the clocks and faults.
struct Rig<'a> {
    setup: &'a Setup,
    bus: Bus,
    joints: Vec<NodeId>,
    clocks: Clocks<'a>,
    start_ns: u64,
    /// Attacker nodes and what each does.
    attackers: Vec<(NodeId, Attacker)>,
}

impl Rig<'_> {
    /// Every delivery due at `now` to the joints' sides.
    fn deliver(&mut self, sides: &mut [Side], tally: &mut Tally, now: u64) {
        for (j, &node) in self.joints.iter().enumerate() {
            while let Some(d) = self.bus.recv(node, now) {
                let t_rx = self.clocks.seen(&sides[j], j, d.at_ns);
                let ok = sides[j].on_frame(&d.frame, t_rx, j);
                if ok {
                    self.count_attack(d.from, tally);
                }
                if ok && carries(d.frame.id()) && !matches!(sides[j], Side::Mdlg(_)) {
                    tally.accepted[j] += 1;
                }
            }
            if let Side::Mdlg(ip) = &sides[j] {
                tally.accepted[j] = u64::from(ip.next_seq());
            }
        }
    }

    /// Counts a frame from `from` that a node took, if an attacker sent it.
    fn count_attack(&self, from: NodeId, tally: &mut Tally) {
        if let Some((_, a)) = self.attackers.iter().find(|(n, _)| *n == from) {
            if a.kind().replays() {
                tally.replayed_accepted += 1;
            } else {
                tally.forged_accepted += 1;
            }
        }
    }

    /// The attackers: what they heard, then what they send now.
    fn attack(&mut self, now: u64) {
        for (node, a) in &mut self.attackers {
            while let Some(d) = self.bus.recv(*node, now) {
                a.observe(&d.frame, d.at_ns);
            }
            for f in a.poll(now) {
                // A full queue drops the attacker's frame.
                let _ = self.bus.send(*node, f, now, None);
            }
        }
    }

    /// One 1 ms tick of the joints, drives and arm at bus time `now`
    /// (tick `k`).
    fn step_plant(
        &mut self,
        (sides, plant): (&mut [Side], &mut Plant),
        tally: &mut Tally,
        (k, now): (u64, u64),
    ) -> anyhow::Result<()> {
        let setup = self.setup;
        let duration = setup.traj.duration();
        let status_every = (STATUS_PERIOD_S / DT).round() as u64;
        let ferr = setup
            .faults
            .ferr
            .map(|(j, t)| (j, self.start_ns + (t * 1e9) as u64));
        let st = plant.arm.state();
        let ts = (now as f64 - self.start_ns as f64) * 1e-9;
        let g = setup.chain.gravity_torques(&st.q, 0.0);
        let mut tau = [0.0; 6];
        let mut qref = [0.0; 6];
        for j in 0..6 {
            let axis = &mut plant.axes[j];
            let pos = axis.encoder(st.q[j]);
            // A failed position sensor on one joint: its predicate sees a
            // reading 0.1 rad off (the drive itself is unaffected).
            let sensed = match ferr {
                Some((fj, at)) if fj == j && now >= at => pos + 0.1,
                _ => pos,
            };
            let fb = Feedback {
                position: sensed,
                velocity: st.v[j],
                torque: 0.0,
            };
            let t_local = self.clocks.seen(&sides[j], j, now);
            let out = sides[j].tick(t_local, ts, fb, &plant.holds[j]);
            if out.stopping && tally.stop_start[j].is_none() {
                tally.stop_start[j] = Some(ts);
            }
            if let (Side::Mdlg(ip), true) = (&sides[j], (0.0..=duration).contains(&ts)) {
                if let Some(tj) = ip.stream_time(self.clocks.local(j, now)) {
                    tally.clock_err_us = tally.clock_err_us.max((tj - ts).abs() * 1e6);
                }
            }
            if let Some(f) = out.status {
                let _ = self.bus.send(self.joints[j], f, now, None);
            }
            let r = out.reference;
            plant.holds[j] = r;
            tally.stopped[j] |= out.stopping;
            tally.underruns[j] = out.underruns;
            qref[j] = r.p;
            let o = axis.control(r, st.q[j], g[j], DT);
            tau[j] = o.torque + axis.friction(st.v[j]);
            if k % status_every == (j as u64 % status_every) && !matches!(sides[j], Side::Mdlg(_)) {
                let _ = self
                    .bus
                    .send(self.joints[j], baseline_status(j, pos, r.p)?, now, None);
            }
        }
        let st = plant.arm.step(&tau);
        if (0.0..=duration + 1e-9).contains(&ts) {
            let poses = plant.arm.link_poses();
            tally
                .motion
                .record(setup, ts, &qref, &plant.holds, &st.q, &poses);
        }
        Ok(())
    }
}

/// Runs one method through bus, joints and arm.
pub fn run(setup: &Setup, method: Method) -> anyhow::Result<MethodRun> {
    let Launch {
        mut sender,
        numbers,
        start_ns,
        mut sides,
    } = launch(setup, method)?;
    let (bus, master, joints, attacker_nodes) = build_bus(setup, start_ns);
    let earlier = if setup.attacks.contains(&AttackKind::Replay) {
        earlier_session(setup, method)?
    } else {
        Vec::new()
    };
    let trailer = if setup.secure {
        mdlg_secure::TRAILER
    } else {
        0
    };
    let attackers = attacker_nodes
        .into_iter()
        .zip(&setup.attacks)
        .map(|(n, &k)| {
            let a = Attacker::new(k, setup.seed, trailer).with_earlier(earlier.clone());
            (n, a)
        })
        .collect();
    let mut rig = Rig {
        setup,
        bus,
        joints,
        clocks: Clocks {
            faults: &setup.faults,
        },
        start_ns,
        attackers,
    };
    let mut plant = Plant::new(setup);
    let mut tally = Tally::default();
    let end_ns = start_ns + (setup.traj.duration() * 1e9).round() as u64 + 300 * DT_NS;
    let planned_traj = match &sender {
        Sender::Master(m) => m.segment_frames().len() as u64,
        Sender::Fixed { frames, .. } => {
            frames.iter().filter(|p| carries(p.frame.id())).count() as u64
        }
    };
    let silent_ns = setup
        .faults
        .master_silent
        .map(|t| start_ns + (t * 1e9) as u64);
    for k in 0..=end_ns / DT_NS {
        let now = k * DT_NS;
        let master_up = silent_ns.is_none_or(|s| now < s);
        // Master: due frames, in order; a full queue retries next tick.
        if master_up {
            sender.transmit(&mut rig.bus, master, now, &mut tally.stats);
        }
        rig.attack(now);
        rig.bus.poll(now);
        rig.deliver(&mut sides, &mut tally, now);
        // Master: status frames carry each joint's acknowledgement and
        // fault; then its timers (halt, go-back-N) and what they made due.
        while let Some(d) = rig.bus.recv(master, now) {
            if let (true, Sender::Master(m)) = (master_up, &mut sender) {
                if m.on_frame(d.at_ns, &d.frame).is_ok() {
                    rig.count_attack(d.from, &mut tally);
                }
            }
        }
        if let (true, Sender::Master(m)) = (master_up, &mut sender) {
            m.handle_timeout(now);
            sender.transmit(&mut rig.bus, master, now, &mut tally.stats);
        }
        rig.step_plant((&mut sides, &mut plant), &mut tally, (k, now))?;
    }
    let retransmissions = match &sender {
        Sender::Master(m) => m.stats().retransmissions,
        Sender::Fixed { .. } => 0,
    };
    let mut report = tally.report(
        method,
        (numbers, planned_traj, retransmissions),
        &rig.bus,
        end_ns,
    );
    report.secure = matches!(&sender, Sender::Master(m) if m.is_secure());
    report.attack = setup
        .attacks
        .iter()
        .map(|k| k.name())
        .collect::<Vec<_>>()
        .join(",");
    report.attack_frames = rig.attackers.iter().map(|(_, a)| a.sent()).sum();
    report.auth_rejected = match &sender {
        Sender::Master(m) => m.stats().auth_rejected,
        Sender::Fixed { .. } => 0,
    } + sides
        .iter()
        .filter_map(|s| match s {
            Side::Mdlg(ip) => ip.auth_stats().map(|a| u64::from(a.rejected)),
            _ => None,
        })
        .sum::<u64>();
    Ok(MethodRun {
        report,
        series: tally.motion.series,
        bus: rig.bus,
        start_ns,
    })
}

impl Tally {
    /// The report row: `counts` are the numbers per joint, the trajectory
    /// frames planned and the master's retransmissions.
    fn report(
        &self,
        method: Method,
        (numbers, planned_traj, retransmissions): (u64, u64, u64),
        bus: &Bus,
        end_ns: u64,
    ) -> MethodReport {
        let m = bus.metrics();
        let accepted = self.accepted.iter().min().copied().unwrap_or(0);
        let lost = planned_traj - accepted.min(planned_traj);
        MethodReport {
            name: method.name().into(),
            numbers,
            payload_bytes: self.stats.payload_bytes,
            frames: self.stats.frames,
            wire_bits: self.stats.wire_bits,
            bus_load_pct: m.mean_load_pct(end_ns),
            setup_bytes: self.stats.setup_bytes,
            ref_err_max_rad: self.motion.ref_err.max(),
            ref_err_rms_rad: self.motion.ref_err.rms(),
            tcp_err_max_mm: self.motion.tcp_err.max() * 1e3,
            tcp_err_rms_mm: self.motion.tcp_err.rms() * 1e3,
            deadline_misses: m.deadline_misses(),
            stops: self.stopped.iter().filter(|&&s| s).count() as u64,
            segments_lost: lost,
            underrun_ticks: self.underruns.iter().max().copied().unwrap_or(0),
            clock_err_max_us: self.clock_err_us,
            retransmissions,
            stop_time_s: self.stop_start.iter().flatten().copied().reduce(f64::min),
            stop_spread_ms: spread_ms(&self.stop_start),
            max_ref_step_rad: self.motion.max_step,
            secure: false,
            attack: String::new(),
            attack_frames: 0,
            forged_accepted: self.forged_accepted,
            replayed_accepted: self.replayed_accepted,
            auth_rejected: 0,
        }
    }
}

/// Frames of "yesterday's program", which a replay attacker recorded: the
/// same method playing this trajectory with joint 1 offset by 0.05 rad,
/// in the secured mode's previous session (`SESSION - 1`, which the joints
/// accepted then) when the run is secured. A master's frames as it sends
/// them over the stream's duration with no joint answering (so its resends
/// are among them), at most 5,000.
fn earlier_session(setup: &Setup, method: Method) -> anyhow::Result<Vec<FdFrame>> {
    let t = setup.traj.times().to_vec();
    let cols = (0..setup.traj.joints())
        .map(|j| {
            let off = if j == 0 { 0.05 } else { 0.0 };
            setup.traj.joint(j).iter().map(|q| q + off).collect()
        })
        .collect();
    let earlier = Setup {
        traj: Arc::new(Trajectory::new(t, cols)?),
        attacks: Vec::new(),
        ..setup.clone()
    };
    let launch = if method == Method::Mdlg {
        let (m, numbers, sides) = methods::mdlg::plan_session(&earlier, SESSION - 1)?;
        Launch {
            sender: Sender::Master(Box::new(m)),
            numbers,
            start_ns: methods::BASE_START_NS,
            sides,
        }
    } else {
        launch(&earlier, method)?
    };
    let end = launch.start_ns + (setup.traj.duration() * 1e9) as u64;
    let mut out = Vec::new();
    match launch.sender {
        Sender::Master(mut m) => {
            for k in 0..=end / DT_NS {
                let now = k * DT_NS;
                m.handle_timeout(now);
                while let Some(tx) = m.poll_transmit(now) {
                    out.push(tx.frame);
                }
                if out.len() >= 5000 {
                    break;
                }
            }
        }
        Sender::Fixed { frames, .. } => out.extend(frames.iter().take(5000).map(|p| p.frame)),
    }
    out.truncate(5000);
    Ok(out)
}

/// The circle trajectory of `circle` for `chain`, at [`DT`].
pub fn circle_trajectory(chain: &Chain, circle: &Circle) -> anyhow::Result<Trajectory> {
    let c = Circle { dt: DT, ..*circle };
    let path = c.generate(chain)?;
    let cols: Vec<Vec<f64>> = (0..6)
        .map(|j| path.q.iter().map(|q| q[j]).collect())
        .collect();
    Ok(Trajectory::new(path.t, cols)?)
}

/// Resamples any trajectory to [`DT`] from t = 0 (Catmull–Rom between its
/// samples; exact where the input is already at 1 ms).
pub fn resample(traj: &Trajectory) -> anyhow::Result<Trajectory> {
    let t = traj.times();
    let t0 = t[0];
    let dur = traj.duration();
    let n = (dur / DT).floor() as usize + 1;
    let mut cols: Vec<Vec<f64>> = (0..6).map(|_| Vec::with_capacity(n)).collect();
    let mut players: Vec<KnotPlayer> = (0..6)
        .map(|j| {
            let mut p = KnotPlayer::default();
            for (i, &ti) in t.iter().enumerate() {
                let q = if j < traj.joints() {
                    traj.joint(j)[i]
                } else {
                    0.0
                };
                p.push(Knot {
                    t: ti - t0,
                    p: q,
                    v: None,
                });
            }
            p.complete = true;
            p
        })
        .collect();
    let mut times = Vec::with_capacity(n);
    for k in 0..n {
        let tk = k as f64 * DT;
        times.push(tk);
        for (j, p) in players.iter_mut().enumerate() {
            cols[j].push(p.eval(tk).map_or(0.0, |s| s.p));
        }
    }
    Ok(Trajectory::new(times, cols)?)
}
