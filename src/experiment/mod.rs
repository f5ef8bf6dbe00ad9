//! The paper's experiment end to end, for any transport method: the master
//! turns a joint trajectory into frames, `bus-sim` carries them (with the
//! joints' status frames sharing the bus), six joints rebuild their
//! references and drive `joint-sim` motor models, and `arm-sim` moves the
//! arm; the tool path is read from Rapier's link poses.
//!
//! Methods and their frames (identifiers outside MDLg's own set are the
//! baselines' and are documented here, not in the wire format):
//! - `mdlg`: the default encoder; `mdlg-wire` segment frames (0x100) sent
//!   ahead of need (at most [`LEAD_S`] early, all of them before the start
//!   if they fit), `Start`/`End` control (0x010), time sync every 100 ms
//!   (0x020); joints run `joint-sim`'s interpreter.
//! - `paper`: the published method (`mdlg_core::paper`); its grown atoms
//!   travel first as setup frames (0x183, f32 samples), its α and β as f32
//!   in 64-byte frames (0x182, 4-byte header + 15 numbers) ahead of need.
//!   The joints play the encoder's in-memory result once the frames that
//!   carry a segment have arrived (the frames are sized, sent and timed, not
//!   parsed).
//! - `csp-1khz`: six INT32 targets (10 nrad units) in one 24-byte broadcast
//!   (0x180) per 1 ms cycle, three cycles ahead; the drive interpolates
//!   with Catmull–Rom velocities.
//! - `stream-25ms`: the same at 25 ms (what the paper's simulation fed).
//! - `pvt`: 8-byte PVT records per joint (position i32 in 10 nrad, velocity
//!   24-bit in µrad/s, time u8 in ms to the next knot), six per 48-byte
//!   frame (0x181), knots chosen greedily (common to all joints) so that
//!   Hermite interpolation meets `tol`.

pub mod faults;
mod knots;
pub mod output;

use std::sync::Arc;

use arm_sim::{Arm, ArmConfig, Chain, Circle};
use bus_sim::{Bus, BusConfig, NodeConfig, NodeId, Phy};
use joint_sim::motor::{Axis, DriveParams, IRB4600_LOAD_INERTIA};
use joint_sim::{Config as JointConfig, Feedback, Interpreter, Mode};
use mdlg_core::encoder::{encode, EncoderParams};
use mdlg_core::paper::{self, PaperEncoding, PaperParams};
use mdlg_core::poly::{Continuity, State};
use mdlg_core::Trajectory;
use mdlg_wire::msg::{self, Command, Fault, Message};
use mdlg_wire::timing::exact_bits;
use mdlg_wire::FdFrame;
use serde::Serialize;

pub use faults::{FaultSpec, FaultSpecError};
pub use knots::{Knot, KnotPlayer};

/// Earliest a segment frame is sent before it is needed \[s\].
pub const LEAD_S: f64 = 0.3;
/// Servo tick and physics step \[s\].
pub const DT: f64 = 1e-3;
const DT_NS: u64 = 1_000_000;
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
}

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

/// A frame the master sends.
#[derive(Debug, Clone, Copy)]
struct Planned {
    at_ns: u64,
    frame: FdFrame,
    deadline_ns: Option<u64>,
    setup: bool,
}

enum Side {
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

/// Set-point unit \[rad\].
const SP_UNIT: f64 = 1e-8;
/// PVT velocity unit [rad/s].
const PVT_V_UNIT: f64 = 1e-6;
const ID_SETPOINT: u16 = 0x180;
const ID_PVT: u16 = 0x181;
const ID_PAPER: u16 = 0x182;

fn q_at(traj: &Trajectory, k: usize) -> [f64; 6] {
    core::array::from_fn(|j| {
        if j < traj.joints() {
            traj.joint(j)[k.min(traj.len() - 1)]
        } else {
            0.0
        }
    })
}

fn setpoint_frame(q: &[f64; 6]) -> FdFrame {
    let mut d = [0u8; 24];
    for j in 0..6 {
        let z = (q[j] / SP_UNIT)
            .round()
            .clamp(i32::MIN as f64, i32::MAX as f64) as i32;
        d[4 * j..4 * j + 4].copy_from_slice(&z.to_le_bytes());
    }
    FdFrame::new(ID_SETPOINT, &d).expect("24 bytes")
}

fn pvt_frame(q: &[f64; 6], v: &[f64; 6], dur_ms: u8) -> FdFrame {
    let mut d = [0u8; 48];
    for j in 0..6 {
        let p = (q[j] / SP_UNIT)
            .round()
            .clamp(i32::MIN as f64, i32::MAX as f64) as i32;
        let vv = (v[j] / PVT_V_UNIT)
            .round()
            .clamp(-(1 << 23) as f64, ((1 << 23) - 1) as f64) as i32;
        d[8 * j..8 * j + 4].copy_from_slice(&p.to_le_bytes());
        d[8 * j + 4..8 * j + 7].copy_from_slice(&vv.to_le_bytes()[..3]);
        d[8 * j + 7] = dur_ms;
    }
    FdFrame::new(ID_PVT, &d).expect("48 bytes")
}

fn i24(b: &[u8]) -> i32 {
    let x = i32::from_le_bytes([b[0], b[1], b[2], 0]);
    (x << 8) >> 8
}

impl Side {
    fn on_frame(&mut self, f: &FdFrame, now_ns: u64, joint: usize) -> bool {
        match self {
            Side::Mdlg(ip) => ip.on_frame(f, now_ns).is_ok(),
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
                        let r = &d[8 * joint..8 * joint + 8];
                        let p = f64::from(i32::from_le_bytes(r[..4].try_into().unwrap())) * SP_UNIT;
                        let v = f64::from(i24(&r[4..7])) * PVT_V_UNIT;
                        player.push(Knot {
                            t: *next_t,
                            p,
                            v: Some(v),
                        });
                        *next_t += f64::from(r[7]) * 1e-3;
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
    fn tick(
        &mut self,
        now_ns: u64,
        ts: f64,
        fb: Feedback,
        hold: &State,
    ) -> (State, bool, u64, Option<FdFrame>) {
        match self {
            Side::Mdlg(ip) => {
                let t = ip.tick(now_ns, Some(fb));
                let stopped = matches!(t.mode, Mode::Stopping | Mode::Stopped);
                (t.reference, stopped, 0, t.status)
            }
            Side::Knots { player, .. } => {
                let s = player.eval(ts).unwrap_or(*hold);
                (s, false, player.underruns, None)
            }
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
                (*last, false, *underruns, None)
            }
        }
    }
}

/// Greedy PVT knots: from each knot, the farthest next knot (≤ 255 ms)
/// such that Hermite interpolation with the exact knot velocities meets
/// `tol` at every 1 ms sample of every joint.
fn pvt_knots(traj: &Trajectory, tol: f64) -> Vec<usize> {
    let n = traj.len();
    let vel = |j: usize, k: usize| -> f64 {
        let q = traj.joint(j);
        if k == 0 || k + 1 >= n {
            0.0
        } else {
            (q[k + 1] - q[k - 1]) / (2.0 * DT)
        }
    };
    let fits = |a: usize, b: usize| -> bool {
        for j in 0..traj.joints() {
            let q = traj.joint(j);
            let h = (b - a) as f64 * DT;
            // What the drive will get: positions and velocities quantised.
            let qp = |x: f64| (x / SP_UNIT).round() * SP_UNIT;
            let qv = |x: f64| (x / PVT_V_UNIT).round() * PVT_V_UNIT;
            let (v0, v1) = (qv(vel(j, a)) * h, qv(vel(j, b)) * h);
            let (pa, pb) = (qp(q[a]), qp(q[b]));
            for k in a + 1..b {
                let s = (k - a) as f64 / (b - a) as f64;
                let (p, _, _) = knots::hermite(pa, v0, pb, v1, s);
                if (p - q[k]).abs() > tol {
                    return false;
                }
            }
        }
        true
    };
    let mut out = vec![0];
    let mut a = 0;
    while a + 1 < n {
        let mut best = a + 1;
        let mut b = a + 1;
        while b < n && b - a <= 255 {
            if fits(a, b) {
                best = b;
            } else if b - a > 8 {
                break;
            }
            b += 1;
        }
        out.push(best);
        a = best;
    }
    out
}

struct Plan {
    frames: Vec<Planned>,
    numbers: u64,
    start_ns: u64,
}

fn control(cmd: Command, at_us: u32) -> FdFrame {
    msg::encode(&Message::Control { cmd, at_us }).expect("8 bytes")
}

fn plan(setup: &Setup, method: Method) -> anyhow::Result<(Plan, Vec<Side>)> {
    let traj = &setup.traj;
    let n = traj.len();
    let duration = traj.duration();
    let phy = setup.phy;
    let frame_ns = |f: &FdFrame| phy.frame_ns(f).unwrap_or(200_000);
    let mut frames = Vec::new();
    let base_start = 100 * DT_NS;
    let at = |start: u64, t: f64| start + (t * 1e9).round() as u64;
    let lead_ns = (LEAD_S * 1e9) as u64;
    let mut sides = Vec::new();
    let (numbers, start_ns) = match method {
        Method::Mdlg => {
            let enc = encode(
                traj,
                &EncoderParams {
                    tol: setup.tol,
                    continuity: Continuity::C1,
                    ..EncoderParams::default()
                },
            )?;
            let start = base_start;
            let tick = enc.start.config.tick();
            let mut sched = mdlg_core::stream::Schedule::new(enc.start.config.joints);
            let mut row_i = 0usize;
            let mut k = 0u64;
            let mut out = Vec::new();
            let rows = enc.rows.clone();
            msg::pack_stream(&enc.start, &rows, |f| out.push(f))?;
            let mut slot = 0u64;
            for f in out {
                // Rows in this frame: read its header.
                let nrows = usize::from(f.data()[3]);
                // Needed when its first row starts: when the segments that
                // row continues end.
                let needed = at(start, sched.start() as f64 * tick);
                let send = needed.saturating_sub(lead_ns).max(slot);
                frames.push(Planned {
                    at_ns: send,
                    frame: f,
                    deadline_ns: Some(needed),
                    setup: false,
                });
                slot = send + frame_ns(&f);
                for r in &rows[row_i..(row_i + nrows).min(rows.len())] {
                    sched.advance(r);
                }
                row_i += nrows;
                k += 1;
            }
            let _ = k;
            // Control frames go out after the segment frames they follow,
            // never at a time-sync instant (a sync queued behind them would
            // arrive late).
            let last = frames.last().map_or(0, |p| p.at_ns + frame_ns(&p.frame));
            let after_first = frames.first().map_or(0, |p| p.at_ns + frame_ns(&p.frame));
            frames.push(Planned {
                at_ns: after_first,
                frame: control(Command::Start, (start / 1000) as u32),
                deadline_ns: Some(start),
                setup: false,
            });
            frames.push(Planned {
                at_ns: last,
                frame: control(Command::End, (last / 1000) as u32),
                deadline_ns: None,
                setup: false,
            });
            // Two more copies of each, 20 and 40 ms later, against loss.
            for d in [20 * DT_NS, 40 * DT_NS] {
                frames.push(Planned {
                    at_ns: after_first + d,
                    frame: control(Command::Start, (start / 1000) as u32),
                    deadline_ns: None,
                    setup: false,
                });
                frames.push(Planned {
                    at_ns: last + d,
                    frame: control(Command::End, ((last + d) / 1000) as u32),
                    deadline_ns: None,
                    setup: false,
                });
            }
            let numbers: u64 = rows
                .iter()
                .map(|r| r.blocks.iter().map(|b| u64::from(b.n)).sum::<u64>())
                .sum();
            for j in 0..6 {
                sides.push(Side::Mdlg(Box::new(Interpreter::new(JointConfig {
                    joint: j as u8,
                    status_period_us: (STATUS_PERIOD_S * 1e6) as u32,
                    ..JointConfig::default()
                }))));
            }
            (numbers, start)
        }
        Method::Paper => {
            let pe = Arc::new(paper::encode(traj, &PaperParams::default())?);
            let cost = pe.cost_of(|_| true);
            // Setup: the grown atoms as f32 samples in one setup transfer
            // (descriptor with length and CRC-32, then 61-byte chunks).
            let (setup, _) = crate::baselines::paper_frames(&pe)?;
            let setup_frames = setup.len() as u64;
            let mut t = 0u64;
            for f in setup {
                frames.push(Planned {
                    at_ns: t,
                    frame: f,
                    deadline_ns: None,
                    setup: true,
                });
                t += frame_ns(&f);
            }
            let start = base_start.max(t + 20 * DT_NS).div_ceil(DT_NS) * DT_NS;
            // Realtime: each segment's α (and β) in start-time order.
            let mut segs: Vec<(f64, usize)> = Vec::new();
            for pj in &pe.joints {
                let mut st = 0.0;
                for s in &pj.segments {
                    segs.push((st, s.alpha.len() + 1));
                    st += s.beta * pj.t_s;
                }
            }
            segs.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut coverage = Vec::new();
            let mut numbers_in = 0usize;
            let mut frame_first: Option<f64> = None;
            let mut seq = 0u16;
            let mut slot = 0u64;
            let mut flush = |first: f64, count: usize, seq: &mut u16, frames: &mut Vec<Planned>| {
                let mut d = [0u8; 64];
                d[..2].copy_from_slice(&seq.to_le_bytes());
                d[2] = count as u8;
                let f = FdFrame::padded(ID_PAPER, &d[..4 + 4 * count]).expect("≤ 64 bytes");
                let needed = at(start, first);
                let send = needed.saturating_sub(lead_ns).max(slot);
                slot = send + frame_ns(&f);
                frames.push(Planned {
                    at_ns: send,
                    frame: f,
                    deadline_ns: Some(needed),
                    setup: false,
                });
                *seq += 1;
            };
            for &(st, cnt) in &segs {
                let mut left = cnt;
                while left > 0 {
                    let first = *frame_first.get_or_insert(st);
                    let take = left.min(15 - numbers_in);
                    numbers_in += take;
                    left -= take;
                    if numbers_in == 15 {
                        coverage.push(first);
                        flush(first, 15, &mut seq, &mut frames);
                        numbers_in = 0;
                        frame_first = None;
                    }
                }
            }
            if numbers_in > 0 {
                coverage.push(frame_first.unwrap_or(0.0));
                flush(
                    frame_first.unwrap_or(0.0),
                    numbers_in,
                    &mut seq,
                    &mut frames,
                );
            }
            // Frame k makes the stream playable up to frame k+1's first segment.
            let mut cov: Vec<f64> = coverage.iter().skip(1).copied().collect();
            cov.push(f64::INFINITY);
            // Playable up to cov[first missing - 1]; store shifted so that
            // coverage[m] = playable-until when frames 0..m arrived.
            let mut until = vec![0.0];
            until.extend(cov);
            let until = Arc::new(until);
            let nframes = seq as usize;
            for j in 0..6 {
                sides.push(Side::Paper {
                    enc: pe.clone(),
                    joint: j.min(pe.joints.len() - 1),
                    covered: 0.0,
                    coverage: until.clone(),
                    setup_needed: setup_frames,
                    setup_got: 0,
                    got: vec![false; nframes],
                    last: State {
                        p: traj.joint(j.min(traj.joints() - 1))[0],
                        v: 0.0,
                        a: 0.0,
                    },
                    underruns: 0,
                });
            }
            (cost.coefficients_and_beta as u64, start)
        }
        Method::Csp1k | Method::Stream25 => {
            let step = if method == Method::Csp1k { 1 } else { 25 };
            let period = step as f64 * DT;
            let start = base_start;
            let mut k = 0usize;
            let mut i = 0u64;
            while k < n {
                let f = setpoint_frame(&q_at(traj, k));
                let t_k = k as f64 * DT;
                // Needed when playback reaches knot k − 2 (Catmull–Rom).
                let needed = at(start, (t_k - 2.0 * period).max(0.0));
                let send = at(start, t_k - 3.0 * period).min(needed);
                let send = if t_k < 3.0 * period {
                    i * frame_ns(&f)
                } else {
                    send
                };
                frames.push(Planned {
                    at_ns: send,
                    frame: f,
                    deadline_ns: Some(needed),
                    setup: false,
                });
                i += 1;
                if k + 1 == n {
                    break;
                }
                k = (k + step).min(n - 1);
            }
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
                    pvt: false,
                    next_t: 0.0,
                    period,
                    start_ns: start,
                });
            }
            (6 * i, start)
        }
        Method::Pvt => {
            let ks = pvt_knots(traj, setup.tol);
            let start = base_start;
            let vel = |j: usize, k: usize| -> f64 {
                if j >= traj.joints() || k == 0 || k + 1 >= n {
                    0.0
                } else {
                    (traj.joint(j)[k + 1] - traj.joint(j)[k - 1]) / (2.0 * DT)
                }
            };
            let mut slot = 0u64;
            for (i, &k) in ks.iter().enumerate() {
                let dur = ks.get(i + 1).map_or(0, |&b| (b - k) as u8);
                let v: [f64; 6] = core::array::from_fn(|j| vel(j, k));
                let f = pvt_frame(&q_at(traj, k), &v, dur);
                // Knot i is needed when playback enters the interval before it.
                let prev = if i == 0 { 0 } else { ks[i - 1] };
                let needed = at(start, prev as f64 * DT);
                let send = needed.saturating_sub(20 * DT_NS).max(slot);
                slot = send + frame_ns(&f);
                frames.push(Planned {
                    at_ns: send,
                    frame: f,
                    deadline_ns: Some(needed),
                    setup: false,
                });
            }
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
                    pvt: true,
                    next_t: 0.0,
                    period: 0.0,
                    start_ns: start,
                });
            }
            (3 * 6 * ks.len() as u64, start)
        }
    };
    let last_segment_ns = frames
        .iter()
        .filter(|p| p.frame.id() == msg::ID_SEGMENTS)
        .map(|p| p.at_ns)
        .max()
        .unwrap_or(0);
    if method == Method::Mdlg {
        // Time sync every 100 ms until the end, stamped with the expected
        // delivery instant (controller delay + frame + processing).
        let end = start_ns + (duration * 1e9) as u64 + 300 * DT_NS;
        let mut t = 0u64;
        let mut seq = 0u8;
        let node = NodeConfig::new("");
        while t <= end {
            // The stamp changes the frame's stuffing, hence its length:
            // iterate to the fixed point (two or three rounds).
            let mut f = msg::encode(&Message::TimeSync { seq, time_ns: t }).expect("8 bytes");
            for _ in 0..4 {
                let lat = node.tx_delay_ns + frame_ns(&f) - phy.nominal_ns(3) + node.rx_delay_ns;
                f = msg::encode(&Message::TimeSync {
                    seq,
                    time_ns: t + lat,
                })
                .expect("8 bytes");
            }
            frames.push(Planned {
                at_ns: t,
                frame: f,
                deadline_ns: None,
                setup: false,
            });
            // Start and End again every second, 0.5 ms after a sync (never
            // at a sync instant): a joint that lost them learns them late
            // rather than never (both are idempotent).
            if t > 0 && t % (1000 * DT_NS) == 0 {
                frames.push(Planned {
                    at_ns: t + DT_NS / 2,
                    frame: control(Command::Start, (start_ns / 1000) as u32),
                    deadline_ns: None,
                    setup: false,
                });
                if t > last_segment_ns {
                    frames.push(Planned {
                        at_ns: t + DT_NS / 2,
                        frame: control(Command::End, (t / 1000) as u32),
                        deadline_ns: None,
                        setup: false,
                    });
                }
            }
            seq = seq.wrapping_add(1);
            t += 100 * DT_NS;
        }
    }
    frames.sort_by_key(|p| p.at_ns);
    Ok((
        Plan {
            frames,
            numbers,
            start_ns,
        },
        sides,
    ))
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

/// Runs one method through bus, joints and arm.
pub fn run(setup: &Setup, method: Method) -> anyhow::Result<MethodRun> {
    let (plan, mut sides) = plan(setup, method)?;
    let max = setup.phy.max_payload();
    if let Some(p) = plan.frames.iter().find(|p| p.frame.data().len() > max) {
        anyhow::bail!(
            "method {}: its {}-byte frames do not fit this bus ({} bytes at most)",
            method.name(),
            p.frame.data().len(),
            max
        );
    }
    let traj = &setup.traj;
    let duration = traj.duration();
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
            (Some(j), Some((b, t))) if b == j => vec![plan.start_ns + (t * 1e9) as u64],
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
    let params: [DriveParams; 6] =
        core::array::from_fn(|j| DriveParams::irb4600(j, IRB4600_LOAD_INERTIA[j]));
    let mut axes: [Axis; 6] =
        core::array::from_fn(|j| Axis::new(params[j], IRB4600_LOAD_INERTIA[j]));
    let q0 = q_at(traj, 0);
    let mut arm = Arm::new(
        &setup.chain,
        &q0,
        ArmConfig {
            dt: DT,
            armature: core::array::from_fn(|j| params[j].reflected_inertia()),
            ..ArmConfig::default()
        },
    );
    let start_ns = plan.start_ns;
    let end_ns = start_ns + (duration * 1e9).round() as u64 + 300 * DT_NS;
    let steps = end_ns / DT_NS;
    let mut next = 0usize;
    let mut pending: std::collections::VecDeque<Planned> = Default::default();
    let mut series = Series::default();
    let (mut err_max, mut err_sq, mut err_n) = (0.0f64, 0.0f64, 0u64);
    let (mut tcp_max, mut tcp_sq, mut tcp_n) = (0.0f64, 0.0f64, 0u64);
    let mut max_step = 0.0f64;
    let mut clock_err = 0.0f64;
    let mut prev_ref: Option<[State; 6]> = None;
    let mut stopped = [false; 6];
    let mut underruns = [0u64; 6]; // baseline ticks that found a knot missing
                                   // Trajectory-bearing frames each joint accepted.
    let mut accepted = [0u64; 6];
    let carries = |id: u16| matches!(id, msg::ID_SEGMENTS | ID_SETPOINT | ID_PVT | ID_PAPER);
    let planned_traj = plan.frames.iter().filter(|p| carries(p.frame.id())).count() as u64;
    let mut holds: [State; 6] = core::array::from_fn(|j| State {
        p: q0[j],
        v: 0.0,
        a: 0.0,
    });
    let status_every = (STATUS_PERIOD_S / DT).round() as u64;
    let mut traj_stats = (0u64, 0u64, 0u64, 0u64); // frames, payload, bits, setup bytes
                                                   // Master side of the segment protocol: every segment frame by sequence
                                                   // number, when it last went out, and each joint's acknowledgement.
    let seg_frames: Vec<FdFrame> = plan
        .frames
        .iter()
        .filter(|p| p.frame.id() == msg::ID_SEGMENTS)
        .map(|p| p.frame)
        .collect();
    let mut seg_sent_at: Vec<Option<u64>> = vec![None; seg_frames.len()];
    let mut acked = [0u16; 6];
    let mut retransmissions = 0u64;
    let mut halt_sent: Option<u64> = None;
    let mut halt_at_us = 0u32;
    let mut stop_start: [Option<f64>; 6] = [None; 6];
    let silent_ns = fs.master_silent.map(|t| start_ns + (t * 1e9) as u64);
    // Local clocks: joint j runs at 1 + drift_j.
    let local = |j: usize, t: u64| -> u64 {
        let d = fs.drift_of(j) * 1e-6;
        (t as f64 * (1.0 + d)).round() as u64
    };
    let ferr = fs.ferr.map(|(j, t)| (j, start_ns + (t * 1e9) as u64));
    for k in 0..=steps {
        let now = k * DT_NS;
        let master_up = silent_ns.is_none_or(|s| now < s);
        if !master_up {
            pending.clear();
            next = plan.frames.len();
        }
        // Master: due frames, in order; a full queue retries next tick.
        while next < plan.frames.len() && plan.frames[next].at_ns <= now {
            pending.push_back(plan.frames[next]);
            next += 1;
        }
        while let Some(p) = pending.front().copied() {
            let at = p.at_ns.max(bus.now_ns());
            match bus.send(master, p.frame, at, p.deadline_ns) {
                Ok(()) => {
                    pending.pop_front();
                    if p.frame.id() == msg::ID_SEGMENTS {
                        let seq =
                            usize::from(u16::from_le_bytes([p.frame.data()[0], p.frame.data()[1]]));
                        if let Some(s) = seg_sent_at.get_mut(seq) {
                            *s = Some(at);
                        }
                    }
                    if p.setup {
                        traj_stats.3 += p.frame.data().len() as u64;
                    } else {
                        traj_stats.0 += 1;
                        traj_stats.1 += p.frame.data().len() as u64;
                        traj_stats.2 += u64::from(exact_bits(&p.frame).total());
                    }
                }
                Err(_) => break,
            }
        }
        bus.poll(now);
        for (j, &node) in joints.iter().enumerate() {
            while let Some(d) = bus.recv(node, now) {
                // Only MDLg joints run on their own (drifting) clocks; the
                // baselines' drives are slaved to the bus cycle, as CSP
                // drives are to the SYNC frame.
                let t_rx = if matches!(sides[j], Side::Mdlg(_)) {
                    local(j, d.at_ns)
                } else {
                    d.at_ns
                };
                let ok = sides[j].on_frame(&d.frame, t_rx, j);
                if ok && carries(d.frame.id()) && !matches!(sides[j], Side::Mdlg(_)) {
                    accepted[j] += 1;
                }
            }
            if let Side::Mdlg(ip) = &sides[j] {
                accepted[j] = u64::from(ip.next_seq());
            }
        }
        // Master: status frames carry each joint's acknowledgement and fault.
        while let Some(d) = bus.recv(master, now) {
            if let Ok(Message::Status(s)) = msg::decode(&d.frame) {
                let j = usize::from(s.joint).min(5);
                // The full sequence number nearest to what was sent.
                let sent = seg_sent_at.iter().filter(|s| s.is_some()).count() as u16;
                let mut full = (sent & !0xFF) | u16::from(s.next_seq);
                if full > sent {
                    full = full.wrapping_sub(0x100);
                }
                acked[j] = acked[j].max(full.min(sent));
                if s.fault != Fault::None && halt_sent.is_none() && master_up {
                    // The joint reported at once: its fault is one frame
                    // (≈ 0.1 ms) before this delivery.
                    halt_sent = Some(now);
                    halt_at_us = (d.at_ns.saturating_sub(100_000) / 1000) as u32;
                }
            }
        }
        if master_up && method == Method::Mdlg {
            // Halt everyone as soon as one joint reports a fault (three
            // times, 1 ms apart, against loss).
            if let Some(h) = halt_sent {
                if now - h <= 2 * DT_NS {
                    let f = control(Command::Halt, halt_at_us.max(1));
                    let _ = bus.send(master, f, now.max(bus.now_ns()), None);
                }
            }
            // After a halt the stream is abandoned: nothing more to send.
            if halt_sent.is_some() {
                pending.retain(|p| p.frame.id() != msg::ID_SEGMENTS);
            }
            // Go-back-N: a joint whose acknowledgement lags a frame sent
            // more than 20 ms ago gets that frame and the next three again.
            let min_ack = usize::from(*acked.iter().min().unwrap_or(&0));
            if let (None, Some(Some(at))) = (halt_sent, seg_sent_at.get(min_ack)) {
                if now > at + 20 * DT_NS {
                    let upto = (min_ack + 4).min(seg_frames.len());
                    for seq in min_ack..upto {
                        if seg_sent_at[seq].is_some()
                            && bus
                                .send(master, seg_frames[seq], now.max(bus.now_ns()), None)
                                .is_ok()
                        {
                            seg_sent_at[seq] = Some(now);
                            retransmissions += 1;
                            traj_stats.0 += 1;
                            traj_stats.1 += seg_frames[seq].data().len() as u64;
                            traj_stats.2 += u64::from(exact_bits(&seg_frames[seq]).total());
                        }
                    }
                }
            }
        }
        let st = arm.state();
        let ts = (now as f64 - start_ns as f64) * 1e-9;
        let g = setup.chain.gravity_torques(&st.q, 0.0);
        let mut tau = [0.0; 6];
        let mut qref = [0.0; 6];
        for j in 0..6 {
            let pos = axes[j].encoder(st.q[j]);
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
            let t_local = if matches!(sides[j], Side::Mdlg(_)) {
                local(j, now)
            } else {
                now
            };
            let (r, stop, u, status) = sides[j].tick(t_local, ts, fb, &holds[j]);
            if stop && stop_start[j].is_none() {
                stop_start[j] = Some(ts);
            }
            if let (Side::Mdlg(ip), true) = (&sides[j], (0.0..=duration).contains(&ts)) {
                if let Some(tj) = ip.stream_time(local(j, now)) {
                    clock_err = clock_err.max((tj - ts).abs() * 1e6);
                }
            }
            if let Some(f) = status {
                let _ = bus.send(joints[j], f, now, None);
            }
            holds[j] = r;
            stopped[j] |= stop;
            underruns[j] = u;
            qref[j] = r.p;
            let o = axes[j].control(r, st.q[j], g[j], DT);
            tau[j] = o.torque + axes[j].friction(st.v[j]);
            if k % status_every == (j as u64 % status_every) && !matches!(sides[j], Side::Mdlg(_)) {
                let s = msg::Status {
                    joint: j as u8,
                    fault: Fault::None,
                    buffer: 0,
                    next_seq: 0,
                    position_urad: (pos * 1e6) as i32,
                    following_error_nrad: ((r.p - pos) * 1e9).clamp(-2e9, 2e9) as i32,
                };
                let _ = bus.send(joints[j], msg::encode(&Message::Status(s))?, now, None);
            }
        }
        let st = arm.step(&tau);
        if (0.0..=duration + 1e-9).contains(&ts) {
            let ki = ((ts / DT).round() as usize).min(traj.len() - 1);
            let ideal = q_at(traj, ki);
            for j in 0..traj.joints().min(6) {
                let e = (qref[j] - ideal[j]).abs();
                err_max = err_max.max(e);
                err_sq += e * e;
                err_n += 1;
            }
            if let Some(pr) = prev_ref {
                for j in 0..traj.joints().min(6) {
                    let p: State = pr[j];
                    let carried = p.p + p.v * DT + 0.5 * p.a * DT * DT;
                    max_step = max_step.max((holds[j].p - carried).abs());
                }
            }
            prev_ref = Some(holds);
            let poses = arm.link_poses();
            let tool = (poses[6] * setup.chain.flange).translation.vector;
            let pe = path_error(setup, ts, &tool);
            tcp_max = tcp_max.max(pe);
            tcp_sq += pe * pe;
            tcp_n += 1;
            series.t.push(ts);
            series.q_ref.push(qref);
            series.q.push(st.q);
            series.tool.push([tool.x, tool.y, tool.z]);
            series.path_err.push(pe);
            if ki % 10 == 0 {
                series.links.push((ts, poses));
            }
        }
    }
    let m = bus.metrics();
    let lost = planned_traj
        - accepted
            .iter()
            .min()
            .copied()
            .unwrap_or(0)
            .min(planned_traj);
    let report = MethodReport {
        name: method.name().into(),
        numbers: plan.numbers,
        payload_bytes: traj_stats.1,
        frames: traj_stats.0,
        wire_bits: traj_stats.2,
        bus_load_pct: m.mean_load_pct(end_ns),
        setup_bytes: traj_stats.3,
        ref_err_max_rad: err_max,
        ref_err_rms_rad: (err_sq / err_n.max(1) as f64).sqrt(),
        tcp_err_max_mm: tcp_max * 1e3,
        tcp_err_rms_mm: (tcp_sq / tcp_n.max(1) as f64).sqrt() * 1e3,
        deadline_misses: m.deadline_misses(),
        stops: stopped.iter().filter(|&&s| s).count() as u64,
        segments_lost: lost,
        underrun_ticks: underruns.iter().max().copied().unwrap_or(0),
        clock_err_max_us: clock_err,
        retransmissions,
        stop_time_s: stop_start.iter().flatten().copied().reduce(f64::min),
        stop_spread_ms: {
            let v: Vec<f64> = stop_start.iter().flatten().copied().collect();
            if v.is_empty() {
                0.0
            } else {
                (v.iter().copied().fold(f64::MIN, f64::max)
                    - v.iter().copied().fold(f64::MAX, f64::min))
                    * 1e3
            }
        },
        max_ref_step_rad: max_step,
    };
    Ok(MethodRun {
        report,
        series,
        bus,
        start_ns,
    })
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
