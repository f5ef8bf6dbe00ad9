//! `mdlg play`: a trajectory through the master library (`mdlg-master`) to
//! emulated joints, or to real ones on a CAN-FD interface (feature
//! `socketcan`).

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use mdlg_core::encoder::EncoderParams;
use mdlg_core::read_csv_file;

/// Options of `mdlg play`.
#[derive(clap::Args)]
pub(crate) struct Args {
    /// Input trajectory.
    pub(crate) traj: PathBuf,
    /// Maximum error at every sample [rad].
    #[arg(long, default_value_t = 1e-5)]
    pub(crate) tol: f64,
    /// A SocketCAN interface (for example can0) instead of the emulation.
    #[arg(long)]
    pub(crate) iface: Option<String>,
    /// Stream time 0 this long after the start of the run [ms].
    #[arg(long, default_value_t = 300)]
    pub(crate) start_ms: u64,
}

/// Runs `mdlg play`.
pub(crate) fn run(a: Args) -> Result<()> {
    play(&a.traj, a.tol, a.iface.as_deref(), a.start_ms)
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
