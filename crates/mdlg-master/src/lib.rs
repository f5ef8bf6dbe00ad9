#![doc = include_str!("../README.md")]
#![no_std]
#![forbid(unsafe_code)]

extern crate alloc;

pub mod config;
mod master;

pub use config::{Link, MasterConfig, PathStop};
pub use master::{Event, Master, MasterError, RxError, Stats, Transmit, TxKind};
pub use mdlg_wire::timing::Phy;
