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
    #[arg(short, long, required_unless_present = "mcap")]
    output: Option<PathBuf>,
    /// Also (or instead) write the rebuilt trajectory as a ROS 2 bag:
    /// `sensor_msgs/msg/JointState` messages (CDR) on `--mcap-topic`, for
    /// Foxglove or `ros2 bag play`.
    #[arg(long)]
    mcap: Option<PathBuf>,
    /// Topic of the `--mcap` output.
    #[arg(long, default_value = "/joint_states")]
    mcap_topic: String,
    /// Sample at the times of this trajectory, a CSV or a ROS 2 bag (its
    /// stamps; a bag also gives the output's joint names and start stamp).
    /// Default: every knot tick.
    #[arg(long)]
    at: Option<PathBuf>,
    /// Reading `--at` as a bag (and naming the joints of `--mcap`: with
    /// `--joints`, those names; else the bag's, else joint1, joint2, ...).
    #[command(flatten)]
    bag: crate::input::BagArgs,
}

/// Times to sample at, from `--at`: relative to the first, with the joint
/// names and start stamp of a bag.
struct At {
    times: Vec<f64>,
    names: Option<Vec<String>>,
    t0_ns: i64,
}

fn times_of(p: &std::path::Path, b: &crate::input::BagArgs) -> Result<At> {
    if let Some(bt) = crate::input::read_bag(p, b)? {
        return Ok(At {
            times: bt.traj.times().to_vec(),
            names: Some(bt.names),
            t0_ns: bt.t0_ns,
        });
    }
    let tr = read_csv_file(p).with_context(|| format!("reading {}", p.display()))?;
    Ok(At {
        times: tr.times().iter().map(|t| t - tr.times()[0]).collect(),
        names: None,
        t0_ns: 0,
    })
}

/// Writes the rebuilt trajectory where `-o` and `--mcap` say.
fn write_out(a: &Args, at: &At, out: &Trajectory) -> Result<()> {
    if let Some(o) = &a.output {
        let mut f = std::io::BufWriter::new(
            std::fs::File::create(o).with_context(|| format!("creating {}", o.display()))?,
        );
        write_csv(out, &mut f)?;
    }
    if let Some(m) = &a.mcap {
        let names: Vec<String> = match (&a.bag.joints, &at.names) {
            (Some(n), _) | (None, Some(n)) => n.clone(),
            (None, None) => (1..=out.joints()).map(|j| format!("joint{j}")).collect(),
        };
        if names.len() != out.joints() {
            bail!(
                "{} joint names for a stream of {} joints",
                names.len(),
                out.joints()
            );
        }
        let f = std::io::BufWriter::new(
            std::fs::File::create(m).with_context(|| format!("creating {}", m.display()))?,
        );
        let q: Vec<Vec<f64>> = (0..out.joints()).map(|j| out.joint(j).to_vec()).collect();
        mdlg::bag::write_joint_states(f, &a.mcap_topic, &names, at.t0_ns, out.times(), &q)
            .with_context(|| format!("writing {}", m.display()))?;
    }
    Ok(())
}

/// Runs `mdlg decode`.
pub(crate) fn run(a: Args) -> Result<()> {
    let log = read_log(&a.frames)?;
    let at = a.at.as_deref().map(|p| times_of(p, &a.bag)).transpose()?;
    // A baseline's log (see `mdlg encode --method pvt|stream`)?
    let kind = log
        .iter()
        .find_map(|(_, f)| mdlg_baselines::Kind::from_id(f.id()));
    if let Some(kind) = kind {
        let Some(at) = &at else {
            bail!(
                "{} holds {} frames: give the sample times with --at <traj.csv>",
                a.frames.display(),
                kind.name()
            );
        };
        let times = at.times.clone();
        let joints = log
            .iter()
            .filter(|(_, f)| mdlg_baselines::Kind::from_id(f.id()) == Some(kind))
            .map(|(_, f)| usize::from(f.id() - kind.id_base()) + 1)
            .max()
            .unwrap_or(1);
        let fs: Vec<FdFrame> = log.iter().map(|(_, f)| *f).collect();
        let q = mdlg_baselines::decode(kind, &fs, joints, &times)?;
        let out = Trajectory::new(times, q)?;
        return write_out(&a, at, &out);
    }
    let (start, rows, atoms) = stream_of(&log)?;
    let at = match at {
        Some(at) => at,
        None => {
            let mut sched = mdlg_core::stream::Schedule::new(start.config.joints);
            for r in &rows {
                sched.advance(r);
            }
            let ticks = sched.horizon();
            At {
                times: (0..=ticks)
                    .map(|k| k as f64 * start.config.tick())
                    .collect(),
                names: None,
                t0_ns: 0,
            }
        }
    };
    let q = play_with(&start, &rows, atoms.as_ref(), 0.0, &at.times);
    let out = Trajectory::new(at.times.clone(), q)?;
    write_out(&a, &at, &out)
}
