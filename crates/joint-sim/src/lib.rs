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

pub use interp::{Config, Feedback, Interpreter, Limits, Mode, RxError, Tick};
pub use motor::{Axis, DriveParams, RigidLoad};
pub use stop::{Stop, StopLimits};
