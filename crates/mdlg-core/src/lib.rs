#![doc = include_str!("../README.md")]
#![no_std]
#![forbid(unsafe_code)]

#[cfg(feature = "alloc")]
extern crate alloc;
#[cfg(feature = "std")]
extern crate std;

pub mod alphabet;
pub mod bits;
pub mod math;
pub mod poly;
pub mod poly32;
pub mod stream;

#[cfg(feature = "std")]
pub mod csv_io;
#[cfg(feature = "alloc")]
pub mod encoder;
#[cfg(feature = "alloc")]
mod linalg;
#[cfg(feature = "alloc")]
pub mod paper;
#[cfg(feature = "alloc")]
pub mod segment;
#[cfg(feature = "alloc")]
pub mod trajectory;

#[cfg(feature = "std")]
pub use csv_io::{read_csv, read_csv_file, write_csv, CsvError};
#[cfg(feature = "alloc")]
pub use encoder::{encode, EncodeError, Encoded, EncoderParams, OnlineEncoder};
#[cfg(feature = "alloc")]
pub use trajectory::{Trajectory, TrajectoryError};
