//! The joint side on a Cortex-M3 under QEMU: the recorded PVT5 frames
//! (`assets/frames/pvt5.log`, included at build time) go through six
//! `joint-sim` interpreters at a 1 kHz servo rate, exactly as in
//! `cargo run -p joint-sim --example checksum` on the host; the image prints
//! `checksum 0x%08x samples N` over semihosting and exits with status 0
//! (1 if any frame was refused).
//!
//! `cargo run --release` in this folder (needs `qemu-system-arm` and the
//! `thumbv7m-none-eabi` target).
#![no_std]
#![no_main]
#![forbid(unsafe_code)]

use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use panic_semihosting as _;

const LOG: &str = include_str!("../../../assets/frames/pvt5.log");

#[entry]
fn main() -> ! {
    let p = joint_sim::checksum::play_log::<6>(LOG, 1000, 60_000);
    hprintln!("checksum 0x{:08x} samples {}", p.checksum, p.samples);
    hprintln!(
        "ram Interpreter<16> {} bytes",
        core::mem::size_of::<joint_sim::Interpreter<16>>()
    );
    if p.rejected == 0 {
        debug::exit(debug::EXIT_SUCCESS);
    } else {
        hprintln!("{} frames or lines rejected", p.rejected);
        debug::exit(debug::EXIT_FAILURE);
    }
    loop {}
}
