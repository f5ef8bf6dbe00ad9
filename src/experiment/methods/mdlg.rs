//! MDLg: the default encoder's stream through [`mdlg_master::Master`], the
//! library a controller embeds; the joints run `joint-sim`'s interpreter.
//! The master sends the segment frames (0x100) ahead of need (at most
//! [`crate::experiment::LEAD_S`] early, all of them before the start if
//! they fit), `Start`/`End` (0x010) and a time sync every 100 ms (0x020);
//! it resends from the joints' acknowledgements and halts them all when one
//! faults. Every protocol parameter is `MasterConfig`'s default.

use bus_sim::NodeConfig;
use joint_sim::{Config as JointConfig, Interpreter};
use mdlg_core::encoder::{encode_parallel, EncoderParams};
use mdlg_core::poly::Continuity;
use mdlg_master::{Link, Master, MasterConfig, MasterError};

use super::{Side, BASE_START_NS};
use crate::experiment::{Setup, ARM_KEY, SESSION, STATUS_PERIOD_S};

/// The MDLg master with the stream loaded, the numbers it carries, and the
/// joints; in the secured mode, in session [`SESSION`].
pub(crate) fn plan(setup: &Setup) -> anyhow::Result<(Master, u64, Vec<Side>)> {
    plan_session(setup, SESSION)
}

/// [`plan`] in session `session` when the setup is secured: the master
/// announces it, the joints hold [`ARM_KEY`] and accepted session
/// `SESSION - 1` before (their stored floor).
pub(crate) fn plan_session(
    setup: &Setup,
    session: u32,
) -> anyhow::Result<(Master, u64, Vec<Side>)> {
    let traj = &setup.traj;
    let node = NodeConfig::new("master");
    let cfg = MasterConfig {
        link: Link {
            phy: setup.phy,
            tx_delay_ns: node.tx_delay_ns,
            rx_delay_ns: node.rx_delay_ns,
        },
        ..MasterConfig::default()
    };
    let mut master = Master::new(cfg, traj.joints() as u8)?;
    if setup.secure {
        // A fresh nonce per session (from the run's seed here; a real master
        // draws it from its random number generator).
        let nonce = (setup.seed ^ u64::from(session) << 40).to_le_bytes();
        master.secure(0, ARM_KEY, session, nonce)?;
    }
    let params = EncoderParams {
        tol: setup.tol,
        continuity: Continuity::C1,
        ..EncoderParams::default()
    };
    // The encoder's searches on every core (the same stream, bit for bit,
    // as one thread: `encode_parallel`); it is the longest of the methods'
    // runs, which the circle runs side by side.
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let enc = encode_parallel(traj, &params, threads)?;
    match master.play_encoded(enc, BASE_START_NS) {
        Ok(()) => {}
        Err(MasterError::FrameTooLong { len, max }) => anyhow::bail!(
            "method mdlg: its {len}-byte frames do not fit this bus ({max} bytes at most)"
        ),
        Err(e) => return Err(e.into()),
    }
    let enc = master.encoded().expect("just loaded");
    let numbers: u64 = enc
        .rows
        .iter()
        .map(|r| r.blocks.iter().map(|b| u64::from(b.n)).sum::<u64>())
        .sum();
    let sides = (0..6)
        .map(|j| {
            let mut ip = Interpreter::new(JointConfig {
                joint: j as u8,
                status_period_us: (STATUS_PERIOD_S * 1e6) as u32,
                ..JointConfig::default()
            });
            if setup.secure {
                ip.secure(ARM_KEY, SESSION - 1);
            }
            Side::Mdlg(Box::new(ip))
        })
        .collect();
    Ok((master, numbers, sides))
}
