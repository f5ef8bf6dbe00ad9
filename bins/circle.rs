//! `cargo run --release --bin circle`: the paper's experiment end to end,
//! every transport method on the same arm and bus, in one run. Writes
//! `report.json`, `circle.mcap`, plots and `frames.log` to `--out`.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use arm_sim::{Chain, Circle, Engine};
use bus_sim::Phy;
use clap::Parser;
use indicatif::{ProgressBar, ProgressStyle};
use mdlg::experiment::{self, output, Ideal, Method, Setup};

#[derive(Parser, Debug)]
#[command(
    version,
    about = "The MDLg paper's circle on a simulated IRB 4600, CAN FD bus and joint drives, side by side with industrial practice"
)]
struct Cli {
    /// Methods to run (comma-separated): mdlg, paper, csp-1khz, stream-25ms, pvt.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "mdlg,paper,csp-1khz,stream-25ms,pvt"
    )]
    method: Vec<String>,
    /// MDLg and PVT tolerance on every joint (rad).
    #[arg(long, default_value_t = 1e-6)]
    tol: f64,
    /// Bus bit rates: 1/5, 1/2, 1/8 (CAN FD, Mbit/s) or classic (1 Mbit/s).
    #[arg(long, default_value = "1/5")]
    bus: String,
    /// Arm variant: 40-255 or 60-205.
    #[arg(long, default_value = "40-255")]
    variant: String,
    /// Run this joint trajectory (CSV `t,q1..q6` [s, rad]) instead of the circle.
    #[arg(long)]
    reference: Option<PathBuf>,
    /// Circle duration (s).
    #[arg(long, default_value_t = 12.95)]
    duration: f64,
    /// Circle radius (m).
    #[arg(long, default_value_t = 0.4217)]
    radius: f64,
    /// Output folder.
    #[arg(long, default_value = "out/circle")]
    out: PathBuf,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Seed of the fault draws.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Skip the MCAP file, the plots and the frame log.
    #[arg(long)]
    no_files: bool,
    /// Faults to inject, comma-separated: loss=0.01, biterr=1e-4,
    /// spike=5ms@2%, drift=200ppm, busoff=j3@4s, ferr=j2@6s, master-silent@6s.
    #[arg(long, default_value = "")]
    faults: String,
    /// MDLg in the secured mode: every frame authenticated (AES-CMAC,
    /// 48-bit tag) and fresh; see docs/security.md.
    #[arg(long)]
    secure: bool,
    /// Attacker nodes on the bus, comma-separated: spoof, replay, flood,
    /// random (seeded by --seed).
    #[arg(long, value_delimiter = ',')]
    attack: Vec<String>,
    /// What steps the arm: `articulated` (the chain's articulated-body
    /// dynamics, Runge–Kutta 4 per 1 ms step) or `rapier` (Rapier's
    /// multibody, one solver substep).
    #[arg(long, default_value = "articulated")]
    physics: String,
}

fn phy(s: &str) -> Result<Phy> {
    Ok(match s {
        "1/5" => Phy::FD_1_5,
        "1/2" => Phy::FD_1_2,
        "1/8" => Phy::FD_1_8,
        "classic" => Phy::CLASSIC_1M,
        _ => bail!("--bus {s}: expected 1/5, 1/2, 1/8 or classic"),
    })
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let methods: Vec<Method> = cli
        .method
        .iter()
        .map(|m| Method::from_name(m).with_context(|| format!("--method {m}: unknown method")))
        .collect::<Result<_>>()?;
    if !(cli.tol.is_finite() && cli.tol > 0.0) {
        bail!("--tol must be a positive number of radians");
    }
    let chain = match cli.variant.as_str() {
        "40-255" => Chain::irb4600_40_255(),
        "60-205" => Chain::irb4600_60_205(),
        v => bail!("--variant {v}: expected 40-255 or 60-205"),
    };
    let (traj, ideal) = match &cli.reference {
        Some(p) => {
            let t =
                mdlg_core::read_csv_file(p).with_context(|| format!("reading {}", p.display()))?;
            (experiment::resample(&t)?, Ideal::Reference)
        }
        None => {
            let c = Circle {
                radius: cli.radius,
                duration: cli.duration,
                ..Circle::default()
            };
            (experiment::circle_trajectory(&chain, &c)?, Ideal::Circle(c))
        }
    };
    let faults: experiment::FaultSpec = cli
        .faults
        .parse()
        .map_err(|e| anyhow::anyhow!("--faults: {e}"))?;
    let mut attacks = Vec::new();
    for a in cli.attack.iter().filter(|a| !a.is_empty()) {
        let k = bus_sim::AttackKind::from_name(a)
            .with_context(|| format!("--attack {a}: expected spoof, replay, flood or random"))?;
        if !attacks.contains(&k) {
            attacks.push(k);
        }
    }
    let setup = Setup {
        variant: cli.variant.clone(),
        chain,
        traj: std::sync::Arc::new(traj),
        ideal,
        phy: phy(&cli.bus)?,
        tol: cli.tol,
        seed: cli.seed,
        record: !cli.no_files,
        faults,
        secure: cli.secure,
        attacks,
        physics: match cli.physics.as_str() {
            "articulated" => Engine::Articulated,
            "rapier" => Engine::RAPIER,
            p => bail!("--physics {p}: expected articulated or rapier"),
        },
    };
    let bar = ProgressBar::new(methods.len() as u64);
    bar.set_style(ProgressStyle::with_template(
        "{spinner} [{bar:30}] {pos}/{len} {msg}",
    )?);
    if cli.json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    // The methods are independent runs (each its own bus, joints and arm,
    // seeded alike): one thread each, collected in report order.
    bar.set_message("running");
    let runs = std::thread::scope(|sc| {
        let handles: Vec<_> = methods
            .iter()
            .map(|&m| {
                let (setup, bar) = (&setup, &bar);
                sc.spawn(move || {
                    let r = experiment::run(setup, m);
                    bar.inc(1);
                    r
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a method's run panicked"))
            .collect::<anyhow::Result<Vec<_>>>()
    })?;
    bar.finish_and_clear();
    let report = output::Report::new(&setup, &runs, &cli.faults);
    std::fs::create_dir_all(&cli.out).with_context(|| format!("creating {}", cli.out.display()))?;
    std::fs::write(
        cli.out.join("report.json"),
        serde_json::to_string_pretty(&report)?,
    )?;
    if !cli.no_files {
        output::write_mcap(&cli.out.join("circle.mcap"), &setup, &runs)?;
        output::write_plots(&cli.out, &setup, &runs)?;
        if let Some(r) = runs
            .iter()
            .find(|r| r.report.name == "mdlg")
            .or(runs.first())
        {
            output::write_candump(&cli.out.join("frames.log"), r)?;
        }
    }
    if cli.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "IRB 4600-{} · CAN FD {} · {:.2} s · tol {:e} rad\n",
            setup.variant,
            cli.bus,
            setup.traj.duration(),
            setup.tol
        );
        print!("{}", report.markdown());
        println!("\nwritten to {}", cli.out.display());
    }
    Ok(())
}
