#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

pub mod attack;
pub mod bus;
pub mod config;
pub mod metrics;
pub mod record;
#[cfg(feature = "socketcan")]
pub mod socketcan;

pub use attack::{AttackKind, Attacker};
pub use bus::{Bus, Delivery, ErrorState, NodeId, Record, SendError};
pub use config::{Babble, BusConfig, NodeConfig, NodeFaults, Phy, Spike};
pub use metrics::{IdStats, Latency, Metrics, NodeStats};
