//! `mdlg learn`: motion atoms learned from trajectories, written as the
//! setup transfer's bytes for `mdlg encode --atoms`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use mdlg_core::read_csv_file;

use crate::Cont;

/// Options of `mdlg learn`.
#[derive(clap::Args)]
pub(crate) struct Args {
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
}

/// Runs `mdlg learn`.
pub(crate) fn run(a: Args) -> Result<()> {
    let Args {
        traj,
        tol,
        atoms,
        continuity,
        tag,
        output,
    } = a;
    let trs = traj
        .iter()
        .map(|p| read_csv_file(p).with_context(|| format!("reading {}", p.display())))
        .collect::<Result<Vec<_>>>()?;
    let cont = continuity.continuity();
    let (a, sv) = mdlg::learn::learn(&trs, tol, cont, atoms, tag)?;
    let bytes = mdlg::learn::atoms_bytes(&a);
    std::fs::write(&output, &bytes).with_context(|| format!("writing {}", output.display()))?;
    let total: f64 = sv.iter().map(|s| s * s).sum();
    let kept: f64 = sv.iter().take(atoms).map(|s| s * s).sum();
    eprintln!(
        "{} atoms, {} bytes of setup data; they hold {:.1} % of the segments' shape energy",
        atoms,
        bytes.len(),
        100.0 * kept / total.max(1e-300)
    );
    Ok(())
}
