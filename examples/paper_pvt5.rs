//! The paper's method on the paper's own data: `assets/paper/PVT5.csv`.
//!
//! `cargo run --release --example paper_pvt5 [-- <traj.csv> [eps_accel eps_energy]]`
//!
//! Prints, per joint, the segments, the alphabet (initial and grown atoms),
//! the Gram matrix's condition number, the three cost counts and the maximum
//! error of the reconstruction at the input samples; then totals over the
//! moving joints (the paper's experiment moves axes 1, 2, 3 and 5).

use mdlg_core::{paper, read_csv_file};

/// A joint is "moving" if it leaves its start by more than this \[rad\].
const STILL: f64 = 1e-6;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args
        .first()
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| mdlg::asset("paper/PVT5.csv"));
    let mut params = paper::PaperParams::default();
    if let (Some(a), Some(e)) = (args.get(1), args.get(2)) {
        params.eps_accel = a.parse()?;
        params.eps_energy = e.parse()?;
    }
    let traj = read_csv_file(&path)?;
    let enc = paper::encode(&traj, &params)?;
    let rebuilt = enc.reconstruct(traj.times());
    println!(
        "{}: {} joints, {} samples, {:.3} s; eps_accel {} rad/s^2, eps_energy {} rad^2*s",
        path.display(),
        traj.joints(),
        traj.len(),
        traj.duration(),
        params.eps_accel,
        params.eps_energy
    );
    println!(
        "joint moving segments atoms(grown) L    cond(G)   coeffs +beta  max_err_rad  max_err_deg"
    );
    let mut worst = 0.0f64;
    for (j, pj) in enc.joints.iter().enumerate() {
        let c = pj.cost();
        let err = traj
            .joint(j)
            .iter()
            .zip(&rebuilt[j])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let moving = !traj.is_still(j, STILL);
        if moving {
            worst = worst.max(err);
        }
        println!(
            "q{:<4} {:<6} {:>8} {:>5}({:>2}) {:>5} {:>9.2e} {:>7} {:>5} {:>12.3e} {:>12.5}",
            j + 1,
            if moving { "yes" } else { "no" },
            c.segments,
            c.atoms,
            c.grown_atoms,
            pj.len,
            pj.gram_condition,
            c.coefficients,
            c.coefficients_and_beta,
            err,
            err.to_degrees()
        );
    }
    let c = enc.cost_of(|j| !traj.is_still(j, STILL));
    println!("moving joints:");
    println!("  segments                         {}", c.segments);
    println!("  coefficients (the paper's count) {}", c.coefficients);
    println!(
        "  coefficients + beta              {}",
        c.coefficients_and_beta
    );
    println!(
        "  alphabet: {} atoms, {} grown; {} grown samples; {} samples as the parser stores Sigma_s ({} bytes as f32)",
        c.atoms,
        c.grown_atoms,
        c.grown_samples,
        c.alphabet_samples,
        4 * c.alphabet_samples
    );
    println!(
        "  max joint error                  {:.3e} rad ({:.5} deg)",
        worst,
        worst.to_degrees()
    );
    Ok(())
}
