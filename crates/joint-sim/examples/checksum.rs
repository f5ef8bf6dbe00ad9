//! Plays the recorded PVT5 frames (`assets/frames/pvt5.log`) through six
//! interpreters at 1 kHz and prints `checksum 0x%08x samples N`, the line
//! the firmware prints under QEMU (`firmware/joint-fw`).
//!
//! `cargo run --release -p joint-sim --example checksum`

const LOG: &str = include_str!("../../../assets/frames/pvt5.log");

fn main() {
    let p = joint_sim::checksum::play_log::<6>(LOG, 1000, 60_000);
    println!("checksum 0x{:08x} samples {}", p.checksum, p.samples);
    if p.rejected != 0 {
        eprintln!("{} frames or lines rejected", p.rejected);
        std::process::exit(1);
    }
}
