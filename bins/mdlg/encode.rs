//! `mdlg encode`: a trajectory CSV into a candump log of CAN-FD frames, with
//! a JSON summary measured on the frames as a joint decodes them.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::ValueEnum;
use mdlg_core::encoder::{encode, play_with, Effort, EncoderParams, Spans};
use mdlg_core::stream::{LearnedAtoms, Row, StartRecord};
use mdlg_core::{read_csv_file, Trajectory};
use mdlg_wire::candump::write_line;
use mdlg_wire::msg::{pack_stream_with, Packing};
use mdlg_wire::timing::{exact_bits, worst_bits};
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
    #[arg(long, default_value_t = mdlg_core::encoder::DEFAULT_LOOKAHEAD)]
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
}

/// Runs `mdlg encode`.
pub(crate) fn run(a: Args) -> Result<()> {
    let Args {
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
    } = a;
    let tr = read_csv_file(&traj).with_context(|| format!("reading {}", traj.display()))?;
    if method != EncMethod::Mdlg {
        return encode_baseline(&tr, tol, method, &output, json);
    }
    let continuity = continuity.continuity();
    let atoms = match &atoms {
        Some(p) => {
            let b = std::fs::read(p).with_context(|| format!("reading {}", p.display()))?;
            Some(
                LearnedAtoms::from_bytes(&b)
                    .with_context(|| format!("{}: not a learned-atoms file", p.display()))?,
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
        Some(a) => mdlg::learn::encode_with_atoms(&tr, &params, a)?,
        None => encode(&tr, &params)?,
    };
    let secs = clock.elapsed().as_secs_f64();
    let setup = match &enc.atoms {
        Some(a) => mdlg::learn::atoms_frames(a)?,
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
    std::fs::write(&output, log).with_context(|| format!("writing {}", output.display()))?;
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
            mdlg_core::stream::member_iter(r.members, start.config.joints)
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
    Ok(())
}

fn frames_of(start: &StartRecord, rows: &[Row], packing: Packing) -> Result<Vec<FdFrame>> {
    let mut out = Vec::new();
    pack_stream_with(start, rows, packing, |f| out.push(f))?;
    Ok(out)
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
            let pe = mdlg_core::paper::encode(tr, &mdlg_core::paper::PaperParams::default())?;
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
