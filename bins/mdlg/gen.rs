//! `mdlg gen`: planner-like test trajectories (6 joints, 1 ms).

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::ValueEnum;
use mdlg_core::write_csv;

#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum GenKind {
    /// Jerk-limited, time-synchronised point-to-point moves with rests (Ruckig-like).
    Ptp,
    /// Spline path with a time-optimal, bang-bang acceleration time law (TOPP-RA-like).
    Path,
    /// Human demonstration: overlapping minimum-jerk sub-movements, 22-bit encoder.
    Demo,
}

/// Options of `mdlg gen`.
#[derive(clap::Args)]
pub(crate) struct Args {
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
}

/// Runs `mdlg gen`.
pub(crate) fn run(a: Args) -> Result<()> {
    let Args {
        kind,
        seed,
        duration,
        output,
    } = a;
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
        std::fs::File::create(&output).with_context(|| format!("writing {}", output.display()))?,
    );
    write_csv(&tr, &mut f)?;
    Ok(())
}
