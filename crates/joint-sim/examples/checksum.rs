//! Plays the recorded PVT5 frames (`assets/frames/pvt5.log`) through six
//! interpreters at 1 kHz and prints `checksum 0x%08x samples N`, the line
//! the firmware prints under QEMU (`firmware/joint-fw`). With `--secure`,
//! the secured recording (`assets/frames/pvt5-secured.log`) through joints
//! holding its key: the same line.
//!
//! `cargo run --release -p joint-sim --example checksum [-- --secure]`

const LOG: &str = include_str!("../../../assets/frames/pvt5.log");
const SECURED: &str = include_str!("../../../assets/frames/pvt5-secured.log");

fn main() {
    let secure = std::env::args().any(|a| a == "--secure");
    let p = if secure {
        joint_sim::checksum::play_log_with::<6>(
            SECURED,
            1000,
            60_000,
            Some(joint_sim::checksum::RECORDING_KEY),
        )
    } else {
        joint_sim::checksum::play_log::<6>(LOG, 1000, 60_000)
    };
    println!("checksum 0x{:08x} samples {}", p.checksum, p.samples);
    if p.rejected != 0 {
        eprintln!("{} frames or lines rejected", p.rejected);
        std::process::exit(1);
    }
}
