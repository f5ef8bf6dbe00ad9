//! `mdlg decode`: a trajectory rebuilt from a candump log through the
//! joint-side decoder (or a baseline log through its drive-side
//! interpolation).

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use mdlg_core::encoder::play_with;
use mdlg_core::{read_csv_file, write_csv, Trajectory};
use mdlg_wire::FdFrame;

use crate::log::{read_log, stream_of};

/// Options of `mdlg decode`.
#[derive(clap::Args)]
pub(crate) struct Args {
    /// Input candump log.
    frames: PathBuf,
    /// Output trajectory CSV.
    #[arg(short, long)]
    output: PathBuf,
    /// Sample at the times of this trajectory (default: every knot tick).
    #[arg(long)]
    at: Option<PathBuf>,
}

/// Runs `mdlg decode`.
pub(crate) fn run(a: Args) -> Result<()> {
    let Args { frames, output, at } = a;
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
            let tr = read_csv_file(p).with_context(|| format!("reading {}", p.display()))?;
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
    Ok(())
}
