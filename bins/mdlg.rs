//! `mdlg`: encode, decode and inspect MDLg trajectories as CAN-FD frames.
//!
//! - `mdlg encode <traj.csv> --tol <rad> [--method mdlg|paper|stream|pvt] [--continuity c0|c1|c2] [--spans shared|per-joint|best] [--lookahead N] [--effort best|fast] [--no-warps] [--atoms atoms.bin] -o <frames.log> [--json]`
//! - `mdlg decode <frames.log> -o <recon.csv> [--at <traj.csv>]`
//! - `mdlg inspect <frames.log> [--json]`
//! - `mdlg play <traj.csv> [--tol <rad>] [--iface can0] [--start-ms 300]`:
//!   stream it through the master library to emulated joints, or to real
//!   ones on a CAN-FD interface (feature `socketcan`)
//! - `mdlg learn <traj.csv>... --tol <rad> [--atoms 1..4] -o <atoms.bin>`: learned atoms for `encode --atoms`
//! - `mdlg compare <traj.csv>... --tol <rad>[,<rad>...] [--json]`: MDLg and
//!   every baseline (PVT, Chebyshev, B-spline, decimated set-points) on the
//!   same input, each measured on its decoded frames
//! - `mdlg gen ptp|path|demo [--seed N] [--duration S] -o <traj.csv>`:
//!   planner-like test trajectories

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use mdlg::core::encoder::{encode, play_with, Effort, EncoderParams, Spans};
use mdlg::core::poly::Continuity;
use mdlg::core::stream::LearnedAtoms;
use mdlg::core::stream::{Row, StartRecord};
use mdlg::core::{read_csv_file, write_csv, Trajectory};
use mdlg_wire::candump::{parse_line, write_line};
use mdlg_wire::msg::{decode, pack_stream_with, Message, Packing, SegmentReader};
use mdlg_wire::timing::{exact_bits, worst_bits};
use mdlg_wire::FdFrame;
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "mdlg",
    version,
    about = "MDLg trajectory transport over CAN FD"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Clone, Copy, ValueEnum)]
enum Cont {
    C0,
    C1,
    C2,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum SpansArg {
    /// Every row carries every joint with one span.
    Shared,
    /// Each joint chooses its own spans.
    PerJoint,
    /// Both, keep the shorter stream.
    Best,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum EffortArg {
    /// The full search (fewest bits).
    Best,
    /// Shared spans by a local search from the previous row (two orders of magnitude faster).
    Fast,
}

#[derive(Clone, Copy, ValueEnum)]
enum PackArg {
    /// 64-byte segment frames, the last padded: the fewest frames.
    Full,
    /// The fewest payload bytes (the last frames as short as they can be;
    /// more frames, possibly more wire bits).
    MinPayload,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum EncMethod {
    /// The default encoder (C1, tolerance-guaranteed).
    Mdlg,
    /// The paper's method as published (α, β as f32; grown atoms as setup).
    Paper,
    /// Set-points at the slowest rate that meets tol (linear or cubic at the joint, f32).
    Stream,
    /// 8-byte position-velocity-time records with adaptive knots.
    Pvt,
}

#[derive(Clone, Copy, ValueEnum)]
enum GenKind {
    /// Jerk-limited, time-synchronised point-to-point moves with rests (Ruckig-like).
    Ptp,
    /// Spline path with a time-optimal, bang-bang acceleration time law (TOPP-RA-like).
    Path,
    /// Human demonstration: overlapping minimum-jerk sub-movements, 22-bit encoder.
    Demo,
}

#[derive(Subcommand)]
enum Cmd {
    /// Encode a trajectory CSV (`t,q1,...,qN`, s and rad) into a candump log of CAN-FD frames.
    Encode {
        /// Input trajectory.
        traj: PathBuf,
        /// Maximum error at every sample [rad].
        #[arg(long)]
        tol: f64,
        /// Transport.
        #[arg(long, value_enum, default_value = "mdlg")]
        method: EncMethod,
        /// Continuity at segment joins (mdlg).
        #[arg(long, value_enum, default_value = "c1")]
        continuity: Cont,
        /// How segment spans are chosen (mdlg).
        #[arg(long, value_enum, default_value = "best")]
        spans: SpansArg,
        /// Per-joint search: candidates judged with the segment that would
        /// follow each (1 = plain greedy; more costs time).
        #[arg(long, default_value_t = mdlg::core::encoder::DEFAULT_LOOKAHEAD)]
        lookahead: usize,
        /// Search effort (mdlg): `fast` uses shared spans whatever `--spans` says.
        #[arg(long, value_enum, default_value = "best")]
        effort: EffortArg,
        /// No time-warped blocks (mdlg, full search; the start record then
        /// says so and blocks spend no bit on it).
        #[arg(long)]
        no_warps: bool,
        /// No shared time laws (mdlg, full search; the start record then
        /// says so and rows spend no bit on it).
        #[arg(long)]
        no_laws: bool,
        /// How segment frames are sized (mdlg).
        #[arg(long, value_enum, default_value = "full")]
        pack: PackArg,
        /// Learned atoms (from `mdlg learn`): sent first as setup frames and
        /// used where they pay; dropped if the stream plus the setup would
        /// not be shorter (mdlg).
        #[arg(long)]
        atoms: Option<PathBuf>,
        /// Output candump log.
        #[arg(short, long)]
        output: PathBuf,
        /// Print a JSON summary on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Rebuild a trajectory from a candump log, through the joint-side decoder
    /// (or a `pvt` / `stream` log through its drive-side interpolation).
    Decode {
        /// Input candump log.
        frames: PathBuf,
        /// Output trajectory CSV.
        #[arg(short, long)]
        output: PathBuf,
        /// Sample at the times of this trajectory (default: every knot tick).
        #[arg(long)]
        at: Option<PathBuf>,
    },
    /// Bits and errors of MDLg and every baseline on the same trajectories.
    Compare {
        /// Input trajectories.
        #[arg(required = true)]
        traj: Vec<PathBuf>,
        /// Tolerances [rad], comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "1e-4,1e-5")]
        tol: Vec<f64>,
        /// JSON output.
        #[arg(long)]
        json: bool,
    },
    /// Write a planner-like test trajectory (6 joints, 1 ms).
    Gen {
        /// Class of trajectory.
        #[arg(value_enum)]
        kind: GenKind,
        /// Seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Approximate duration [s].
        #[arg(long, default_value_t = 20.0)]
        duration: f64,
        /// Output CSV.
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Learn motion atoms from trajectories (principal shapes of their
    /// segments' bubble parts) and write the alphabet's setup bytes.
    Learn {
        /// Training trajectories.
        #[arg(required = true)]
        traj: Vec<PathBuf>,
        /// Tolerance the training trajectories are encoded at [rad].
        #[arg(long)]
        tol: f64,
        /// Atoms to keep, 1 ..= 4.
        #[arg(long, default_value_t = 4)]
        atoms: usize,
        /// Continuity the atoms are for.
        #[arg(long, value_enum, default_value = "c1")]
        continuity: Cont,
        /// Tag (also the setup transfer number).
        #[arg(long, default_value_t = 1)]
        tag: u8,
        /// Output file (the setup transfer's bytes).
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Stream a trajectory through the master library (`mdlg-master`) to
    /// joints: emulated ones on the emulated bus, or real ones on a CAN-FD
    /// interface with `--iface` (feature `socketcan`); prints the events and
    /// each joint's last status.
    Play {
        /// Input trajectory.
        traj: PathBuf,
        /// Maximum error at every sample [rad].
        #[arg(long, default_value_t = 1e-5)]
        tol: f64,
        /// A SocketCAN interface (for example can0) instead of the emulation.
        #[arg(long)]
        iface: Option<String>,
        /// Stream time 0 this long after the start of the run [ms].
        #[arg(long, default_value_t = 300)]
        start_ms: u64,
    },
    /// Frames, payload bytes and wire bits per message kind.
    Inspect {
        /// Input candump log.
        frames: PathBuf,
        /// JSON output.
        #[arg(long)]
        json: bool,
    },
}

fn frames_of(start: &StartRecord, rows: &[Row], packing: Packing) -> Result<Vec<FdFrame>> {
    let mut out = Vec::new();
    pack_stream_with(start, rows, packing, |f| out.push(f))?;
    Ok(out)
}

fn read_log(path: &PathBuf) -> Result<Vec<(u64, FdFrame)>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let (t, _, f) =
            parse_line(line).map_err(|e| anyhow::anyhow!("{}:{}: {e}", path.display(), i + 1))?;
        out.push((t, f));
    }
    Ok(out)
}

/// Decodes a log's setup frames (learned atoms, if any) and segment frames
/// into the start record, the rows and the atoms.
fn stream_of(frames: &[(u64, FdFrame)]) -> Result<(StartRecord, Vec<Row>, Option<LearnedAtoms>)> {
    let mut rd = SegmentReader::new();
    let mut start = None;
    let mut rows = Vec::new();
    let mut buf =
        vec![0u8; mdlg::core::stream::LearnedAtoms::byte_len(mdlg::core::stream::MAX_ATOMS)];
    let mut setup = mdlg_wire::setup::SetupReader::new(&mut buf);
    let mut atoms = None;
    for (i, (_, f)) in frames.iter().enumerate() {
        match decode(f).with_context(|| format!("frame {}", i + 1))? {
            Message::Segments(s) => {
                rd.read(&s, |st| start = Some(*st), |r| rows.push(*r))
                    .with_context(|| format!("frame {}", i + 1))?;
            }
            Message::Setup(_) => {
                setup
                    .on_frame(f)
                    .map_err(|e| anyhow::anyhow!("frame {}: {e}", i + 1))?;
                if let Some((_, mdlg::atoms::SETUP_LEARNED_ATOMS, data)) = setup.data() {
                    atoms = Some(
                        LearnedAtoms::from_bytes(data)
                            .with_context(|| format!("frame {}: learned atoms", i + 1))?,
                    );
                }
            }
            _ => {}
        }
    }
    match start {
        Some(s) => Ok((s, rows, atoms)),
        None => bail!("no start record in the log"),
    }
}

/// `mdlg play`: the same loop over the emulated bus or a real interface.
fn play(path: &std::path::Path, tol: f64, iface: Option<&str>, start_ms: u64) -> Result<()> {
    use mdlg::play::{self, EmulatedJoints};
    use mdlg_master::{Master, MasterConfig};
    let tr = read_csv_file(path).with_context(|| format!("reading {}", path.display()))?;
    let mut master = Master::new(MasterConfig::default(), tr.joints() as u8)?;
    let params = EncoderParams {
        tol,
        ..EncoderParams::default()
    };
    let start_ns = start_ms * 1_000_000;
    master.play(&tr, &params, start_ns)?;
    println!(
        "{}: {} joints, {:.3} s, {} segment frames",
        path.display(),
        tr.joints(),
        tr.duration(),
        master.segment_frames().len()
    );
    // Played out, or stopped, well before this.
    let timeout = start_ns + ((tr.duration() + 2.0) * 1e9) as u64;
    let show = |now: u64, e: &mdlg_master::Event| println!("{:9.3} s  {e:?}", now as f64 * 1e-9);
    let out = match iface {
        None => {
            let mut link = EmulatedJoints::new(tr.joints(), master.config().link.phy);
            let mut t = 0u64;
            let clock = move || {
                let now = t;
                t += 1_000_000;
                now
            };
            play::play(&mut master, &mut link, clock, timeout, show)
        }
        Some(name) => play_can(&mut master, name, timeout, show)?,
    };
    for (j, s) in out.status.iter().enumerate() {
        match s {
            Some(s) => println!(
                "joint {}: fault {:?}, acknowledged frame {}, {} segments queued, at {:+.6} rad, following error {} nrad",
                j + 1,
                s.fault,
                out.acked.get(j).copied().unwrap_or(0),
                s.buffer,
                f64::from(s.position_urad) * 1e-6,
                s.following_error_nrad
            ),
            None => println!("joint {}: no status received", j + 1),
        }
    }
    let st = out.stats;
    println!(
        "master: {} frames sent ({} segment, {} resent, {} syncs, {} control), {} status frames, {} refused",
        st.frames_sent, st.segment_frames, st.retransmissions, st.time_syncs, st.controls, st.status_frames, out.refused
    );
    if !out.done {
        bail!("the move neither played out nor stopped before the timeout");
    }
    Ok(())
}

#[cfg(feature = "socketcan")]
fn play_can(
    master: &mut mdlg_master::Master,
    iface: &str,
    timeout: u64,
    show: impl FnMut(u64, &mdlg_master::Event),
) -> Result<mdlg::play::PlayOutcome> {
    let mut link =
        mdlg::play::socketcan::CanLink::open(iface).with_context(|| format!("opening {iface}"))?;
    // The master's clock: this process's monotonic time, one tick per ms.
    let t0 = std::time::Instant::now();
    let mut next = 0u64;
    let clock = move || {
        let target = std::time::Duration::from_nanos(next);
        if let Some(wait) = target.checked_sub(t0.elapsed()) {
            std::thread::sleep(wait);
        }
        next += 1_000_000;
        t0.elapsed().as_nanos() as u64
    };
    let out = mdlg::play::play(master, &mut link, clock, timeout, show);
    if link.errors > 0 {
        eprintln!("{iface}: {} send or receive errors", link.errors);
    }
    Ok(out)
}

#[cfg(not(feature = "socketcan"))]
fn play_can(
    _: &mut mdlg_master::Master,
    iface: &str,
    _: u64,
    _: impl FnMut(u64, &mdlg_master::Event),
) -> Result<mdlg::play::PlayOutcome> {
    bail!(
        "--iface {iface}: this mdlg was built without SocketCAN (cargo build --features socketcan)"
    )
}

fn main() -> Result<()> {
    match Cli::parse().cmd {
        Cmd::Encode {
            traj,
            tol,
            method,
            continuity,
            spans,
            lookahead,
            effort,
            no_warps,
            no_laws,
            pack,
            atoms,
            output,
            json,
        } => {
            let tr = read_csv_file(&traj).with_context(|| format!("reading {}", traj.display()))?;
            if method != EncMethod::Mdlg {
                return encode_baseline(&tr, tol, method, &output, json);
            }
            let continuity = match continuity {
                Cont::C0 => Continuity::C0,
                Cont::C1 => Continuity::C1,
                Cont::C2 => Continuity::C2,
            };
            let atoms = match &atoms {
                Some(p) => {
                    let b = std::fs::read(p).with_context(|| format!("reading {}", p.display()))?;
                    Some(
                        LearnedAtoms::from_bytes(&b).with_context(|| {
                            format!("{}: not a learned-atoms file", p.display())
                        })?,
                    )
                }
                None => None,
            };
            let params = EncoderParams {
                tol,
                continuity,
                spans: match spans {
                    SpansArg::Shared => Spans::Shared,
                    SpansArg::PerJoint => Spans::PerJoint,
                    SpansArg::Best => Spans::Best,
                },
                lookahead,
                effort: match effort {
                    EffortArg::Best => Effort::Best,
                    EffortArg::Fast => Effort::Fast,
                },
                warps: !no_warps,
                laws: !no_laws,
                ..Default::default()
            };
            let clock = std::time::Instant::now();
            let enc = match &atoms {
                Some(a) => mdlg::atoms::encode_with_atoms(&tr, &params, a)?,
                None => encode(&tr, &params)?,
            };
            let secs = clock.elapsed().as_secs_f64();
            let setup = match &enc.atoms {
                Some(a) => mdlg::atoms::atoms_frames(a)?,
                None => Vec::new(),
            };
            let frames = frames_of(
                &enc.start,
                &enc.rows,
                match pack {
                    PackArg::Full => Packing::Full,
                    PackArg::MinPayload => Packing::MinPayload,
                },
            )?;
            let mut log = String::new();
            for (i, f) in setup.iter().chain(&frames).enumerate() {
                write_line(&mut log, i as u64 * 1000, "can0", f)?;
                log.push('\n');
            }
            std::fs::write(&output, log)
                .with_context(|| format!("writing {}", output.display()))?;
            // Measured on the frames, as a joint decodes them.
            let all: Vec<(u64, FdFrame)> = setup.iter().chain(&frames).map(|f| (0, *f)).collect();
            let (start, rows, got_atoms) = stream_of(&all)?;
            let r = play_with(&start, &rows, got_atoms.as_ref(), tr.times()[0], tr.times());
            let (mut max, mut sq, mut cnt) = (0.0f64, 0.0f64, 0usize);
            for j in 0..tr.joints() {
                for (a, b) in tr.joint(j).iter().zip(&r[j]) {
                    max = max.max((a - b).abs());
                    sq += (a - b) * (a - b);
                    cnt += 1;
                }
            }
            let setup_payload: usize = setup.iter().map(|f| f.data().len()).sum();
            let setup_exact: u32 = setup.iter().map(|f| exact_bits(f).total()).sum();
            let atom_blocks: usize = rows
                .iter()
                .map(|r| {
                    mdlg::core::stream::member_iter(r.members, start.config.joints)
                        .filter(|&j| r.blocks[j].atoms)
                        .count()
                })
                .sum();
            let payload: usize = frames.iter().map(|f| f.data().len()).sum();
            let exact: u32 = frames.iter().map(|f| exact_bits(f).total()).sum();
            let worst: u32 = frames
                .iter()
                .map(|f| worst_bits(f.data().len()).total())
                .sum();
            let summary = serde_json::json!({
                "joints": tr.joints(),
                "samples": tr.len(),
                "duration_s": tr.duration(),
                "segments": enc.rows.iter().map(|r| r.members.count_ones() as usize).sum::<usize>(),
                "rows": enc.rows.len(),
                "realtime": {"frames": frames.len(), "payload_bytes": payload, "wire_bits_exact": exact, "wire_bits_worst": worst},
                "setup": {"frames": setup.len(), "payload_bytes": setup_payload, "wire_bits_exact": setup_exact},
                "atoms": {"offered": atoms.is_some(), "used": enc.atoms.is_some(), "atom_blocks": atom_blocks},
                "stream_bits": enc.bits(),
                "max_abs_err_rad": max,
                "rms_err_rad": (sq / cnt as f64).sqrt(),
                "encode_seconds": secs,
            });
            if json {
                println!("{summary}");
            } else {
                eprintln!(
                    "{} rows, {} frames, {} payload bytes, {} wire bits (worst {}), max error {:.3e} rad",
                    enc.rows.len(),
                    frames.len(),
                    payload,
                    exact,
                    worst,
                    max
                );
            }
        }
        Cmd::Decode { frames, output, at } => {
            let log = read_log(&frames)?;
            // A baseline's log (see `mdlg encode --method pvt|stream`)?
            let kind = log
                .iter()
                .find_map(|(_, f)| mdlg::baselines::Kind::from_id(f.id()));
            if let Some(kind) = kind {
                let Some(p) = &at else {
                    bail!(
                        "{} holds {} frames: give the sample times with --at <traj.csv>",
                        frames.display(),
                        kind.name()
                    );
                };
                let tr = read_csv_file(p).with_context(|| format!("reading {}", p.display()))?;
                let times: Vec<f64> = tr.times().iter().map(|t| t - tr.times()[0]).collect();
                let joints = log
                    .iter()
                    .filter(|(_, f)| mdlg::baselines::Kind::from_id(f.id()) == Some(kind))
                    .map(|(_, f)| usize::from(f.id() - kind.id_base()) + 1)
                    .max()
                    .unwrap_or(1);
                let fs: Vec<FdFrame> = log.iter().map(|(_, f)| *f).collect();
                let q = mdlg::baselines::decode(kind, &fs, joints, &times)?;
                let out = Trajectory::new(times, q)?;
                let mut f = std::io::BufWriter::new(std::fs::File::create(&output)?);
                write_csv(&out, &mut f)?;
                return Ok(());
            }
            let (start, rows, atoms) = stream_of(&log)?;
            let times: Vec<f64> = match &at {
                Some(p) => {
                    let tr =
                        read_csv_file(p).with_context(|| format!("reading {}", p.display()))?;
                    tr.times().iter().map(|t| t - tr.times()[0]).collect()
                }
                None => {
                    let mut sched = mdlg_core::stream::Schedule::new(start.config.joints);
                    for r in &rows {
                        sched.advance(r);
                    }
                    let ticks = sched.horizon();
                    (0..=ticks)
                        .map(|k| k as f64 * start.config.tick())
                        .collect()
                }
            };
            let q = play_with(&start, &rows, atoms.as_ref(), 0.0, &times);
            let out = Trajectory::new(times, q)?;
            let mut f = std::io::BufWriter::new(std::fs::File::create(&output)?);
            write_csv(&out, &mut f)?;
        }
        Cmd::Compare { traj, tol, json } => {
            let mut all = Vec::new();
            for p in &traj {
                let tr = read_csv_file(p).with_context(|| format!("reading {}", p.display()))?;
                for &t in &tol {
                    let figs = mdlg::baselines::compare(&tr, t)
                        .with_context(|| format!("{} at tol {t}", p.display()))?;
                    if !json {
                        print_compare(&p.display().to_string(), t, &figs);
                    }
                    all.push(serde_json::json!({"trajectory": p.display().to_string(), "joints": tr.joints(), "samples": tr.len(), "duration_s": tr.duration(), "tol": t, "methods": figs}));
                }
            }
            if json {
                println!("{}", serde_json::Value::Array(all));
            }
        }
        Cmd::Gen {
            kind,
            seed,
            duration,
            output,
        } => {
            if !(duration.is_finite() && duration > 0.0 && duration <= 3600.0) {
                bail!("--duration {duration}: expected 0 < s ≤ 3600");
            }
            let kind = match kind {
                GenKind::Ptp => mdlg::gen::Kind::Ptp,
                GenKind::Path => mdlg::gen::Kind::Path,
                GenKind::Demo => mdlg::gen::Kind::Demo,
            };
            let tr = mdlg::gen::generate(
                kind,
                &mdlg::gen::GenParams {
                    seed,
                    duration,
                    ..Default::default()
                },
            );
            let mut f = std::io::BufWriter::new(
                std::fs::File::create(&output)
                    .with_context(|| format!("writing {}", output.display()))?,
            );
            write_csv(&tr, &mut f)?;
        }
        Cmd::Learn {
            traj,
            tol,
            atoms,
            continuity,
            tag,
            output,
        } => {
            let trs = traj
                .iter()
                .map(|p| read_csv_file(p).with_context(|| format!("reading {}", p.display())))
                .collect::<Result<Vec<_>>>()?;
            let cont = match continuity {
                Cont::C0 => Continuity::C0,
                Cont::C1 => Continuity::C1,
                Cont::C2 => Continuity::C2,
            };
            let (a, sv) = mdlg::atoms::learn(&trs, tol, cont, atoms, tag)?;
            let bytes = mdlg::atoms::atoms_bytes(&a);
            std::fs::write(&output, &bytes)
                .with_context(|| format!("writing {}", output.display()))?;
            let total: f64 = sv.iter().map(|s| s * s).sum();
            let kept: f64 = sv.iter().take(atoms).map(|s| s * s).sum();
            eprintln!(
                "{} atoms, {} bytes of setup data; they hold {:.1} % of the segments' shape energy",
                atoms,
                bytes.len(),
                100.0 * kept / total.max(1e-300)
            );
        }
        Cmd::Play {
            traj,
            tol,
            iface,
            start_ms,
        } => play(&traj, tol, iface.as_deref(), start_ms)?,
        Cmd::Inspect { frames, json } => {
            let log = read_log(&frames)?;
            let mut kinds: std::collections::BTreeMap<&str, (usize, usize, u64, u64)> =
                Default::default();
            for (_, f) in &log {
                let baseline = mdlg::baselines::Kind::from_id(f.id()).map(|k| k.name()).or(
                    (mdlg::baselines::ID_PAPER..mdlg::baselines::ID_PAPER + 16)
                        .contains(&f.id())
                        .then_some("paper"),
                );
                let kind = match decode(f) {
                    _ if baseline.is_some() => baseline.unwrap_or_default(),
                    Ok(Message::Setup(_)) => "setup",
                    Ok(Message::Segments(_)) => "segments",
                    Ok(Message::Control { .. }) => "control",
                    Ok(Message::EmergencyStop { .. }) => "emergency_stop",
                    Ok(Message::TimeSync { .. }) => "time_sync",
                    Ok(Message::Status(_)) => "status",
                    Ok(_) => "other",
                    Err(_) => "invalid",
                };
                let e = kinds.entry(kind).or_default();
                e.0 += 1;
                e.1 += f.data().len();
                e.2 += u64::from(exact_bits(f).total());
                e.3 += u64::from(worst_bits(f.data().len()).total());
            }
            let total = kinds.values().fold((0, 0, 0, 0), |a, v| {
                (a.0 + v.0, a.1 + v.1, a.2 + v.2, a.3 + v.3)
            });
            if json {
                let per: serde_json::Map<String, serde_json::Value> = kinds
                    .iter()
                    .map(|(k, v)| (k.to_string(), serde_json::json!({"frames": v.0, "payload_bytes": v.1, "wire_bits_exact": v.2, "wire_bits_worst": v.3})))
                    .collect();
                println!(
                    "{}",
                    serde_json::json!({"kinds": per, "total": {"frames": total.0, "payload_bytes": total.1, "wire_bits_exact": total.2, "wire_bits_worst": total.3}})
                );
            } else {
                println!(
                    "{:<16} {:>7} {:>9} {:>11} {:>11}",
                    "kind", "frames", "payload", "bits exact", "bits worst"
                );
                for (k, v) in kinds.iter().chain(std::iter::once((&"total", &total))) {
                    println!("{:<16} {:>7} {:>9} {:>11} {:>11}", k, v.0, v.1, v.2, v.3);
                }
            }
        }
    }
    Ok(())
}

fn print_compare(name: &str, tol: f64, figs: &[mdlg::baselines::Figures]) {
    let best = figs
        .iter()
        .filter(|f| !f.method.starts_with("mdlg") && f.error.is_none())
        .map(|f| f.wire_bits)
        .min()
        .unwrap_or(0);
    println!("{name}, tol {tol:e} rad");
    println!(
        "{:<22} {:>8} {:>7} {:>9} {:>10} {:>11} {:>9}",
        "method", "numbers", "frames", "payload", "wire bits", "max err", "vs best"
    );
    for f in figs {
        if let Some(e) = &f.error {
            println!("{:<22} n/a: {e}", f.method);
            continue;
        }
        println!(
            "{:<22} {:>8} {:>7} {:>9} {:>10} {:>11.3e} {:>8.1}%",
            f.method,
            f.numbers,
            f.frames,
            f.payload_bytes,
            f.wire_bits,
            f.max_err_rad,
            100.0 * f.wire_bits as f64 / best.max(1) as f64
        );
    }
    println!();
}

/// `encode --method paper|stream|pvt`: the baseline's frames to a log and the
/// same JSON summary, errors measured on the decoded frames (the paper's on
/// its in-memory reconstruction: its frames carry numbers, not a parseable
/// layout of its alphabet).
fn encode_baseline(
    tr: &Trajectory,
    tol: f64,
    method: EncMethod,
    output: &PathBuf,
    json: bool,
) -> Result<()> {
    use mdlg::baselines::{decode as bdecode, encode as bencode, paper_frames, Kind};
    let clock = std::time::Instant::now();
    let t0 = tr.times()[0];
    let rel: Vec<f64> = tr.times().iter().map(|t| t - t0).collect();
    let (setup, frames, recon, segments, numbers) = match method {
        EncMethod::Paper => {
            let pe = mdlg::core::paper::encode(tr, &mdlg::core::paper::PaperParams::default())?;
            let (setup, frames) = paper_frames(&pe)?;
            let segs: usize = pe.joints.iter().map(|j| j.segments.len()).sum();
            let numbers = pe.cost_of(|_| true).coefficients_and_beta;
            (setup, frames, pe.reconstruct(tr.times()), segs, numbers)
        }
        _ => {
            let kinds: &[Kind] = if method == EncMethod::Pvt {
                &[Kind::Pvt]
            } else {
                &[Kind::DecimatedLinear, Kind::DecimatedCubic]
            };
            let mut best: Option<(Kind, mdlg::baselines::Encoded)> = None;
            let mut last_err = None;
            for &k in kinds {
                let e = match bencode(k, tr, tol) {
                    Ok(e) => e,
                    Err(e) => {
                        last_err = Some(e);
                        continue;
                    }
                };
                let bits = |e: &mdlg::baselines::Encoded| -> u32 {
                    e.frames.iter().map(|f| exact_bits(f).total()).sum()
                };
                if best.as_ref().is_none_or(|b| bits(&e) < bits(&b.1)) {
                    best = Some((k, e));
                }
            }
            let Some((k, e)) = best else {
                return Err(last_err.map_or_else(|| anyhow::anyhow!("no baseline"), Into::into));
            };
            let recon = bdecode(k, &e.frames, tr.joints(), &rel)?;
            let n = e.numbers as usize;
            let joints = tr.joints();
            // Segments between knots (PVT: 3 numbers per record) or
            // set-points (stream: one period value per joint).
            let segs = if k == Kind::Pvt {
                (n / 3).saturating_sub(joints)
            } else {
                n.saturating_sub(2 * joints)
            };
            (Vec::new(), e.frames, recon, segs, n)
        }
    };
    let secs = clock.elapsed().as_secs_f64();
    let mut log = String::new();
    for (i, f) in setup.iter().chain(&frames).enumerate() {
        write_line(&mut log, i as u64 * 1000, "can0", f)?;
        log.push('\n');
    }
    std::fs::write(output, log).with_context(|| format!("writing {}", output.display()))?;
    let (mut max, mut sq, mut cnt) = (0.0f64, 0.0f64, 0usize);
    for j in 0..tr.joints() {
        for (a, b) in tr.joint(j).iter().zip(&recon[j]) {
            let e = (a - b).abs();
            max = if e.is_nan() {
                f64::INFINITY
            } else {
                max.max(e)
            };
            sq += e * e;
            cnt += 1;
        }
    }
    let sum = |fs: &[FdFrame]| -> (usize, u32, u32) {
        (
            fs.iter().map(|f| f.data().len()).sum(),
            fs.iter().map(|f| exact_bits(f).total()).sum(),
            fs.iter().map(|f| worst_bits(f.data().len()).total()).sum(),
        )
    };
    let (pay, exact, worst) = sum(&frames);
    let (spay, sexact, _) = sum(&setup);
    let summary = serde_json::json!({
        "method": match method { EncMethod::Paper => "paper", EncMethod::Stream => "stream", EncMethod::Pvt => "pvt", EncMethod::Mdlg => "mdlg" },
        "joints": tr.joints(),
        "samples": tr.len(),
        "duration_s": tr.duration(),
        "segments": segments,
        "numbers": numbers,
        "realtime": {"frames": frames.len(), "payload_bytes": pay, "wire_bits_exact": exact, "wire_bits_worst": worst},
        "setup": {"frames": setup.len(), "payload_bytes": spay, "wire_bits_exact": sexact},
        "max_abs_err_rad": max,
        "rms_err_rad": (sq / cnt.max(1) as f64).sqrt(),
        "encode_seconds": secs,
    });
    if json {
        println!("{summary}");
    } else {
        eprintln!(
            "{} frames, {} payload bytes, {} wire bits (worst {}), setup {} bytes, max error {:.3e} rad",
            frames.len(),
            pay,
            exact,
            worst,
            spay,
            max
        );
    }
    Ok(())
}
