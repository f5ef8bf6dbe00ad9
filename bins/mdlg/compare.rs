//! `mdlg compare`: MDLg and every baseline on the same trajectories, each
//! measured on its decoded frames.

use std::path::PathBuf;

use anyhow::{Context, Result};

/// Options of `mdlg compare`.
#[derive(clap::Args)]
pub(crate) struct Args {
    /// Input trajectories: CSVs or ROS 2 bags (MCAP).
    #[arg(required = true)]
    traj: Vec<PathBuf>,
    #[command(flatten)]
    bag: crate::input::BagArgs,
    /// Tolerances [rad], comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1e-4,1e-5")]
    tol: Vec<f64>,
    /// JSON output.
    #[arg(long)]
    json: bool,
}

/// Runs `mdlg compare`.
pub(crate) fn run(a: Args) -> Result<()> {
    let Args {
        traj,
        bag,
        tol,
        json,
    } = a;
    let mut all = Vec::new();
    for p in &traj {
        let tr = crate::input::read_trajectory(p, &bag)?;
        for &t in &tol {
            let figs = mdlg_baselines::compare(&tr, t)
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
    Ok(())
}

fn print_compare(name: &str, tol: f64, figs: &[mdlg_baselines::Figures]) {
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
