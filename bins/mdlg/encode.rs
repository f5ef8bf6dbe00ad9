//! `mdlg encode`: a trajectory CSV into a candump log of CAN-FD frames, with
//! a JSON summary measured on the frames as a joint decodes them.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::ValueEnum;
use mdlg_baselines::tally::{candump_log, ErrorStats, FrameTally};
use mdlg_core::encoder::{encode_parallel, play_with, Effort, EncoderParams, Spans};
use mdlg_core::stream::{LearnedAtoms, Row, StartRecord};
use mdlg_core::Trajectory;
use mdlg_wire::msg::{pack_stream_with, Packing};
use mdlg_wire::FdFrame;

use crate::log::stream_of;
use crate::Cont;

#[derive(Clone, Copy, PartialEq, ValueEnum)]
pub(crate) enum SpansArg {
    /// Every row carries every joint with one span.
    Shared,
    /// Each joint chooses its own spans.
    PerJoint,
    /// Both, keep the shorter stream.
    Best,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
pub(crate) enum EffortArg {
    /// The full search (fewest bits).
    Best,
    /// Shared spans by a local search from the previous row (two orders of magnitude faster).
    Fast,
}

#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum PackArg {
    /// 64-byte segment frames, the last padded: the fewest frames.
    Full,
    /// The fewest payload bytes (the last frames as short as they can be;
    /// more frames, possibly more wire bits).
    MinPayload,
}

#[derive(Clone, Copy, PartialEq, ValueEnum)]
pub(crate) enum EncMethod {
    /// The default encoder (C1, tolerance-guaranteed).
    Mdlg,
    /// The paper's method as published (α, β as f32; grown atoms as setup).
    Paper,
    /// Set-points at the slowest rate that meets tol (linear or cubic at the joint, f32).
    Stream,
    /// 8-byte position-velocity-time records with adaptive knots.
    Pvt,
}

/// Options of `mdlg encode`.
#[derive(clap::Args)]
pub(crate) struct Args {
    /// Input trajectory: a CSV, or a ROS 2 bag (MCAP).
    traj: PathBuf,
    #[command(flatten)]
    bag: crate::input::BagArgs,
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
    /// Full search: candidate segments (per-joint spans) or rows (shared
    /// spans) judged with the one that would follow each (1 = plain
    /// greedy; more costs time).
    #[arg(long, default_value_t = mdlg_core::encoder::DEFAULT_LOOKAHEAD)]
    lookahead: usize,
    /// Search effort (mdlg): `fast` uses shared spans whatever `--spans` says.
    #[arg(long, value_enum, default_value = "best")]
    effort: EffortArg,
    /// Threads for the full search's independent searches (0: one per
    /// core). The stream is the same bit for bit whatever the count.
    #[arg(long, default_value_t = 0)]
    threads: usize,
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
}

/// Runs `mdlg encode`.
pub(crate) fn run(a: Args) -> Result<()> {
    let tr = crate::input::read_trajectory(&a.traj, &a.bag)?;
    if a.method != EncMethod::Mdlg {
        return encode_baseline(&tr, a.tol, a.method, &a.output, a.json);
    }
    let atoms = match &a.atoms {
        Some(p) => {
            let b = std::fs::read(p).with_context(|| format!("reading {}", p.display()))?;
            Some(
                LearnedAtoms::from_bytes(&b)
                    .with_context(|| format!("{}: not a learned-atoms file", p.display()))?,
            )
        }
        None => None,
    };
    let params = params_of(&a);
    let clock = std::time::Instant::now();
    let enc = match &atoms {
        Some(at) => mdlg::learn::encode_with_atoms(&tr, &params, at)?,
        None => {
            let threads = match a.threads {
                0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
                n => n,
            };
            encode_parallel(&tr, &params, threads)?
        }
    };
    let secs = clock.elapsed().as_secs_f64();
    let setup = match &enc.atoms {
        Some(at) => mdlg::learn::atoms_frames(at)?,
        None => Vec::new(),
    };
    let packing = match a.pack {
        PackArg::Full => Packing::Full,
        PackArg::MinPayload => Packing::MinPayload,
    };
    let frames = frames_of(&enc.start, &enc.rows, packing)?;
    write_log(&a.output, setup.iter().chain(&frames))?;
    // Measured on the frames, as a joint decodes them.
    let all: Vec<(u64, FdFrame)> = setup.iter().chain(&frames).map(|f| (0, *f)).collect();
    let (start, rows, got_atoms) = stream_of(&all)?;
    let r = play_with(&start, &rows, got_atoms.as_ref(), tr.times()[0], tr.times());
    let err = ErrorStats::between(&tr, &r);
    let atom_blocks: usize = rows
        .iter()
        .map(|r| {
            mdlg_core::stream::member_iter(r.members, start.config.joints)
                .filter(|&j| r.blocks[j].atoms)
                .count()
        })
        .sum();
    let rt = FrameTally::of(&frames);
    let st = FrameTally::of(&setup);
    // What kind of stream the search kept: its continuity, and in a
    // jerk-profile stream how many blocks are profiles.
    let cfg = start.config;
    let (mut profile_blocks, mut blocks) = (0usize, 0usize);
    for r in &rows {
        for j in mdlg_core::stream::member_iter(r.members, cfg.joints) {
            blocks += 1;
            profile_blocks += usize::from(r.blocks[j].profile.is_some());
        }
    }
    let summary = serde_json::json!({
        "joints": tr.joints(),
        "samples": tr.len(),
        "duration_s": tr.duration(),
        "segments": enc.rows.iter().map(|r| r.members.count_ones() as usize).sum::<usize>(),
        "rows": enc.rows.len(),
        "realtime": rt,
        "setup": setup_json(&st),
        "atoms": {"offered": atoms.is_some(), "used": enc.atoms.is_some(), "atom_blocks": atom_blocks},
        "stream": {
            "continuity": format!("C{}", cfg.cont.order()),
            "jerk_profiles": cfg.profiles,
            "blocks": blocks,
            "profile_blocks": profile_blocks,
        },
        "stream_bits": enc.bits(),
        "max_abs_err_rad": err.max(),
        "rms_err_rad": err.rms(),
        "encode_seconds": secs,
    });
    if a.json {
        println!("{summary}");
    } else {
        eprintln!(
            "{} rows, {} frames, {} payload bytes, {} wire bits (worst {}), max error {:.3e} rad",
            enc.rows.len(),
            rt.frames,
            rt.payload_bytes,
            rt.wire_bits_exact,
            rt.wire_bits_worst,
            err.max()
        );
    }
    Ok(())
}

/// The encoder parameters the options ask for.
fn params_of(a: &Args) -> EncoderParams {
    EncoderParams {
        tol: a.tol,
        continuity: a.continuity.continuity(),
        spans: match a.spans {
            SpansArg::Shared => Spans::Shared,
            SpansArg::PerJoint => Spans::PerJoint,
            SpansArg::Best => Spans::Best,
        },
        lookahead: a.lookahead,
        effort: match a.effort {
            EffortArg::Best => Effort::Best,
            EffortArg::Fast => Effort::Fast,
        },
        warps: !a.no_warps,
        laws: !a.no_laws,
        ..EncoderParams::DEFAULT
    }
}

/// Setup traffic's figures (it has no worst case: its frames are sent
/// once, before the motion).
fn setup_json(t: &FrameTally) -> serde_json::Value {
    serde_json::json!({"frames": t.frames, "payload_bytes": t.payload_bytes, "wire_bits_exact": t.wire_bits_exact})
}

/// Writes `frames` to `output` as a candump log, 1 ms apart.
fn write_log<'a>(output: &Path, frames: impl IntoIterator<Item = &'a FdFrame>) -> Result<()> {
    let log = candump_log(frames, "can0", 1000)?;
    std::fs::write(output, log).with_context(|| format!("writing {}", output.display()))
}

fn frames_of(start: &StartRecord, rows: &[Row], packing: Packing) -> Result<Vec<FdFrame>> {
    let mut out = Vec::new();
    pack_stream_with(start, rows, packing, |f| out.push(f))?;
    Ok(out)
}

/// A baseline's frames (setup and real-time), its reconstruction at the
/// samples, and its segments and numbers.
struct BaselineRun {
    setup: Vec<FdFrame>,
    frames: Vec<FdFrame>,
    recon: Vec<Vec<f64>>,
    segments: usize,
    numbers: usize,
}

/// `encode --method paper|stream|pvt`: the baseline's frames to a log and the
/// same JSON summary, errors measured on the decoded frames (the paper's on
/// its in-memory reconstruction: its frames carry numbers, not a parseable
/// layout of its alphabet).
fn encode_baseline(
    tr: &Trajectory,
    tol: f64,
    method: EncMethod,
    output: &Path,
    json: bool,
) -> Result<()> {
    let clock = std::time::Instant::now();
    let b = if method == EncMethod::Paper {
        paper_baseline(tr)?
    } else {
        fixed_baseline(tr, tol, method)?
    };
    let secs = clock.elapsed().as_secs_f64();
    write_log(output, b.setup.iter().chain(&b.frames))?;
    let err = ErrorStats::between(tr, &b.recon);
    let rt = FrameTally::of(&b.frames);
    let st = FrameTally::of(&b.setup);
    let summary = serde_json::json!({
        "method": match method { EncMethod::Paper => "paper", EncMethod::Stream => "stream", EncMethod::Pvt => "pvt", EncMethod::Mdlg => "mdlg" },
        "joints": tr.joints(),
        "samples": tr.len(),
        "duration_s": tr.duration(),
        "segments": b.segments,
        "numbers": b.numbers,
        "realtime": rt,
        "setup": setup_json(&st),
        "max_abs_err_rad": err.max(),
        "rms_err_rad": err.rms(),
        "encode_seconds": secs,
    });
    if json {
        println!("{summary}");
    } else {
        eprintln!(
            "{} frames, {} payload bytes, {} wire bits (worst {}), setup {} bytes, max error {:.3e} rad",
            rt.frames,
            rt.payload_bytes,
            rt.wire_bits_exact,
            rt.wire_bits_worst,
            st.payload_bytes,
            err.max()
        );
    }
    Ok(())
}

/// The paper's method: its frames and its in-memory reconstruction.
fn paper_baseline(tr: &Trajectory) -> Result<BaselineRun> {
    let pe = mdlg_core::paper::encode(tr, &mdlg_core::paper::PaperParams::default())?;
    let (setup, frames) = mdlg_baselines::paper_frames(&pe)?;
    Ok(BaselineRun {
        setup,
        frames,
        recon: pe.reconstruct(tr.times()),
        segments: pe.joints.iter().map(|j| j.segments.len()).sum(),
        numbers: pe.cost_of(|_| true).coefficients_and_beta,
    })
}

/// PVT, or the shorter of the decimated set-point streams, decoded back
/// from its frames.
fn fixed_baseline(tr: &Trajectory, tol: f64, method: EncMethod) -> Result<BaselineRun> {
    use mdlg_baselines::{decode as bdecode, encode as bencode, Kind};
    let kinds: &[Kind] = if method == EncMethod::Pvt {
        &[Kind::Pvt]
    } else {
        &[Kind::DecimatedLinear, Kind::DecimatedCubic]
    };
    let mut best: Option<(Kind, mdlg_baselines::Encoded)> = None;
    let mut last_err = None;
    for &k in kinds {
        let e = match bencode(k, tr, tol) {
            Ok(e) => e,
            Err(e) => {
                last_err = Some(e);
                continue;
            }
        };
        let bits = |e: &mdlg_baselines::Encoded| FrameTally::of(&e.frames).wire_bits_exact;
        if best.as_ref().is_none_or(|b| bits(&e) < bits(&b.1)) {
            best = Some((k, e));
        }
    }
    let Some((k, e)) = best else {
        return Err(last_err.map_or_else(|| anyhow::anyhow!("no baseline"), Into::into));
    };
    let t0 = tr.times()[0];
    let rel: Vec<f64> = tr.times().iter().map(|t| t - t0).collect();
    let recon = bdecode(k, &e.frames, tr.joints(), &rel)?;
    let n = e.numbers as usize;
    let joints = tr.joints();
    // Segments between knots (PVT: 3 numbers per record) or set-points
    // (stream: one period value per joint).
    let segments = if k == Kind::Pvt {
        (n / 3).saturating_sub(joints)
    } else {
        n.saturating_sub(2 * joints)
    };
    Ok(BaselineRun {
        setup: Vec::new(),
        frames: e.frames,
        recon,
        segments,
        numbers: n,
    })
}
