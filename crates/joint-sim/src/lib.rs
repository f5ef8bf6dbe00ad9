#![doc = include_str!("../README.md")]
#![no_std]
#![forbid(unsafe_code)]

#[cfg(feature = "std")]
extern crate std;

pub mod checksum;
pub mod clock;
pub mod interp;
pub mod motor;
pub mod stop;

/// The crate's unit tests' random numbers: xorshift64 from `seed`.
#[cfg(test)]
fn xorshift(mut x: u64) -> impl FnMut() -> u64 {
    move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    }
}

pub use interp::{Config, Feedback, Interpreter, Limits, Mode, RxError, Tick};
pub use motor::{Axis, DriveParams, RigidLoad};
pub use stop::{Stop, StopLimits};
