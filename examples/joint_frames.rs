//! Writes `assets/frames/pvt5.log`: the frames a joint receives for the
//! paper's PVT5 trajectory encoded with the default encoder (tol 6.98e-5
//! rad, C1), with the default schedule (segment frames 1 ms apart, `End`,
//! `Start` 10 ms later, time syncs every 100 ms), and the same frames in
//! the secured mode as `assets/frames/pvt5-secured.log` (session 1 under
//! `joint_sim::checksum::RECORDING_KEY`). The firmware and
//! `cargo run -p joint-sim --example checksum` play them;
//! `tests/joint_frames.rs` checks that it is current.
//!
//! `cargo run --release --example joint_frames`

use mdlg_core::encoder::encode;
use mdlg_core::read_csv_file;

fn main() -> anyhow::Result<()> {
    let tr = read_csv_file(mdlg::asset("paper/PVT5.csv"))?;
    let enc = encode(&tr, &mdlg::recording::PVT5_PARAMS)?;
    let log = mdlg::recording::log(&enc, &Default::default())?;
    let path = mdlg::asset("frames/pvt5.log");
    std::fs::write(&path, &log)?;
    println!("{} lines -> {}", log.lines().count(), path.display());
    let secured = mdlg::recording::log_secured(&enc, &Default::default())?;
    let path = mdlg::asset("frames/pvt5-secured.log");
    std::fs::write(&path, &secured)?;
    println!("{} lines -> {}", secured.lines().count(), path.display());
    Ok(())
}
