#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

pub mod circle;
pub mod dynamics;
pub mod kinematics;
pub mod model;
pub mod physics;

pub use circle::{Circle, JointPath};
pub use dynamics::Dynamics;
pub use model::{Chain, ModelError};
pub use physics::{Arm, ArmConfig, Engine};
