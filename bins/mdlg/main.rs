//! `mdlg`: encode, decode and inspect MDLg trajectories as CAN-FD frames.
//!
//! - `mdlg encode <traj.csv|bag.mcap> [--topic T] [--joints a,b] [--resample] --tol <rad> [--method mdlg|paper|stream|pvt] [--continuity c0|c1|c2] [--spans shared|per-joint|best] [--lookahead N] [--effort best|fast] [--threads N] [--no-warps] [--atoms atoms.bin] -o <frames.log> [--json]`
//! - `mdlg decode <frames.log> [-o <recon.csv>] [--mcap <out.mcap>] [--at <traj.csv|bag.mcap>]`
//! - `mdlg inspect <frames.log> [--json]`
//! - `mdlg play <traj.csv> [--tol <rad>] [--iface can0] [--start-ms 300]`:
//!   stream it through the master library to emulated joints, or to real
//!   ones on a CAN-FD interface (feature `socketcan`)
//! - `mdlg learn <traj.csv>... --tol <rad> [--atoms 1..4] -o <atoms.bin>`: learned atoms for `encode --atoms`
//! - `mdlg compare <traj.csv|bag.mcap>... --tol <rad>[,<rad>...] [--json]`: MDLg and
//!   every baseline (PVT, Chebyshev, B-spline, decimated set-points) on the
//!   same input, each measured on its decoded frames
//! - `mdlg gen ptp|path|demo [--seed N] [--duration S] -o <traj.csv>`:
//!   planner-like test trajectories

mod compare;
mod decode;
mod encode;
mod gen;
mod input;
mod inspect;
mod learn;
mod log;
mod play;

use anyhow::Result;
use clap::{Parser, Subcommand, ValueEnum};
use mdlg_core::poly::Continuity;

#[derive(Parser)]
#[command(
    name = "mdlg",
    version,
    about = "MDLg trajectory transport over CAN FD"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

/// Continuity at segment joins.
#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum Cont {
    C0,
    C1,
    C2,
}

impl Cont {
    pub(crate) fn continuity(self) -> Continuity {
        match self {
            Cont::C0 => Continuity::C0,
            Cont::C1 => Continuity::C1,
            Cont::C2 => Continuity::C2,
        }
    }
}

#[derive(Subcommand)]
enum Cmd {
    /// Encode a trajectory CSV (`t,q1,...,qN`, s and rad) or a ROS 2 bag (MCAP:
    /// JointState or JointTrajectory) into a candump log of CAN-FD frames.
    Encode(encode::Args),
    /// Rebuild a trajectory from a candump log, through the joint-side decoder
    /// (or a `pvt` / `stream` log through its drive-side interpolation).
    Decode(decode::Args),
    /// Bits and errors of MDLg and every baseline on the same trajectories.
    Compare(compare::Args),
    /// Write a planner-like test trajectory (6 joints, 1 ms).
    Gen(gen::Args),
    /// Learn motion atoms from trajectories (principal shapes of their
    /// segments' bubble parts) and write the alphabet's setup bytes.
    Learn(learn::Args),
    /// Stream a trajectory through the master library (`mdlg-master`) to
    /// joints: emulated ones on the emulated bus, or real ones on a CAN-FD
    /// interface with `--iface` (feature `socketcan`); prints the events and
    /// each joint's last status.
    Play(play::Args),
    /// Frames, payload bytes and wire bits per message kind.
    Inspect(inspect::Args),
}

fn main() -> Result<()> {
    match Cli::parse().cmd {
        Cmd::Encode(a) => encode::run(a),
        Cmd::Decode(a) => decode::run(a),
        Cmd::Compare(a) => compare::run(a),
        Cmd::Gen(a) => gen::run(a),
        Cmd::Learn(a) => learn::run(a),
        Cmd::Play(a) => play::run(a),
        Cmd::Inspect(a) => inspect::run(a),
    }
}
