//! Trajectory input for `encode`, `compare`, `learn` and `play`: a CSV
//! (`t,q1,...,qN`) or a ROS 2 bag (MCAP, recognised by its magic bytes)
//! read by `mdlg::bag`.

use std::path::Path;

use anyhow::{Context, Result};
use mdlg::bag::{self, ReadOptions};
use mdlg_core::{read_csv_file, Trajectory};

/// Options for reading a ROS 2 bag (ignored for a CSV).
#[derive(clap::Args, Clone, Default)]
pub(crate) struct BagArgs {
    /// Bag topic with `sensor_msgs/msg/JointState` or
    /// `trajectory_msgs/msg/JointTrajectory` messages (default: the bag's
    /// only such topic).
    #[arg(long)]
    pub topic: Option<String>,
    /// Joints to read from a bag, by name and in this order, comma-separated
    /// (default: the first message's names).
    #[arg(long, value_delimiter = ',')]
    pub joints: Option<Vec<String>>,
    /// Resample a bag's samples to a uniform grid at the median stamp period
    /// (linear interpolation); without it the header stamps are the times.
    #[arg(long)]
    pub resample: bool,
}

impl BagArgs {
    fn options(&self) -> ReadOptions {
        ReadOptions {
            topic: self.topic.clone(),
            joints: self.joints.clone(),
            resample: self.resample,
        }
    }
}

/// Reads `path` as a bag if it is one, else as a CSV.
pub(crate) fn read_trajectory(path: &Path, b: &BagArgs) -> Result<Trajectory> {
    Ok(match read_bag(path, b)? {
        Some(bt) => bt.traj,
        None => read_csv_file(path).with_context(|| format!("reading {}", path.display()))?,
    })
}

/// The bag's trajectory, or `None` when `path` is not an MCAP file.
pub(crate) fn read_bag(path: &Path, b: &BagArgs) -> Result<Option<bag::BagTrajectory>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    if !bag::is_mcap(&bytes) {
        return Ok(None);
    }
    let bt =
        bag::read(&bytes, &b.options()).with_context(|| format!("reading {}", path.display()))?;
    if bt.skipped > 0 {
        eprintln!(
            "{}: skipped {} message(s) on {} that name none of the joints {}",
            path.display(),
            bt.skipped,
            bt.topic,
            bt.names.join(",")
        );
    }
    Ok(Some(bt))
}
