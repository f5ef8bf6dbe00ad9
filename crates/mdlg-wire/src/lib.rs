#![doc = include_str!("../README.md")]
#![no_std]
#![forbid(unsafe_code)]

#[cfg(feature = "std")]
extern crate std;

pub mod candump;
pub mod frame;
pub mod msg;
pub mod setup;
pub mod timing;

pub use frame::{FdFrame, FrameError};
