//! The MDLg workspace's root package: what wires the crates together
//! (the paper's experiment, playback over a bus, the test trajectories,
//! atom learning, recorded frame schedules, ROS 2 bags), with the binaries (`circle`, `mdlg`), benchmarks and end-to-end tests. The
//! codec, the wire format and both ends of the protocol live in the
//! workspace crates (`mdlg_core`, `mdlg_wire`, `mdlg_master`, `joint_sim`),
//! which know nothing of this package.
#![forbid(unsafe_code)]

pub mod bag;
pub mod experiment;
pub mod gen;
pub mod learn;
pub mod play;
pub mod recording;

/// Path of a file under the repository's `assets/` folder.
pub fn asset(rel: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(rel)
}
