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
    /// The secured mode (docs/security.md): the arm's provisioned 128-bit
    /// key, 32 hexadecimal digits in this file.
    #[arg(long, requires = "session_file")]
    pub(crate) key_file: Option<PathBuf>,
    /// The master's last session counter (its non-volatile memory): read,
    /// incremented for this run's session and written back before the run.
    /// A missing file starts at session 1.
    #[arg(long, requires = "key_file")]
    pub(crate) session_file: Option<PathBuf>,
}

/// Runs `mdlg play`.
pub(crate) fn run(a: Args) -> Result<()> {
    let secure = match (&a.key_file, &a.session_file) {
        (Some(k), Some(s)) => Some((read_key(k)?, next_session(s)?)),
        _ => None,
    };
    play(&a.traj, a.tol, a.iface.as_deref(), a.start_ms, secure)
}

/// A 128-bit key from a file of 32 hexadecimal digits (whitespace ignored).
fn read_key(path: &std::path::Path) -> Result<mdlg_secure::Key> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let hex: String = text.chars().filter(|c| !c.is_whitespace()).collect();
    if hex.len() != 32 || !hex.chars().all(|c| c.is_ascii_hexdigit()) {
        bail!(
            "{}: a key is 32 hexadecimal digits (128 bits)",
            path.display()
        );
    }
    let mut k = [0u8; 16];
    for (i, b) in k.iter_mut().enumerate() {
        *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16)?;
    }
    Ok(mdlg_secure::Key(k))
}

/// This run's session counter: one above the one stored in `path`, which
/// is updated first (a session counter is never used twice).
fn next_session(path: &std::path::Path) -> Result<u32> {
    let last = match std::fs::read_to_string(path) {
        Ok(t) => t
            .trim()
            .parse::<u32>()
            .with_context(|| format!("{}: not a session counter", path.display()))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => 0,
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let next = last
        .checked_add(1)
        .context("session counter exhausted: provision a new key")?;
    std::fs::write(path, format!("{next}\n"))
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(next)
}

/// A session nonce: 8 bytes from the operating system's random source
/// (`/dev/urandom`), or where there is none, from the clock and process.
fn nonce() -> [u8; 8] {
    use std::io::Read;
    let mut n = [0u8; 8];
    if std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut n))
        .is_ok()
    {
        return n;
    }
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    (t ^ u64::from(std::process::id()).rotate_left(32)).to_le_bytes()
}

/// `mdlg play`: the same loop over the emulated bus or a real interface.
fn play(
    path: &std::path::Path,
    tol: f64,
    iface: Option<&str>,
    start_ms: u64,
    secure: Option<(mdlg_secure::Key, u32)>,
) -> Result<()> {
    use mdlg::play::{self, EmulatedJoints};
    use mdlg_master::{Master, MasterConfig};
    let tr = read_csv_file(path).with_context(|| format!("reading {}", path.display()))?;
    let mut master = Master::new(MasterConfig::default(), tr.joints() as u8)?;
    if let Some((key, session)) = secure {
        master.secure(0, key, session, nonce())?;
        println!("secured mode: session {session}");
    }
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
            if let Some((key, session)) = secure {
                // The emulated joints last held the session before this one.
                link.secure(key, session - 1);
            }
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
        "master: {} frames sent ({} segment, {} resent, {} syncs, {} control), {} status frames, {} refused ({} failed authentication)",
        st.frames_sent, st.segment_frames, st.retransmissions, st.time_syncs, st.controls, st.status_frames, out.refused, st.auth_rejected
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
