//! The MDLg segment stream: what travels from the master to the joints, as a
//! bit-exact record format (specified in `docs/wire-format.md`, §Segment stream).
//!
//! A stream is one [`StartRecord`] (configuration, initial positions and velocities),
//! then [`Row`]s. Every joint has its own chain of segments, each with its
//! own span. A row carries one segment (a span and a [`Block`] of quantised
//! coefficients) for exactly the joints whose current segments end earliest,
//! that is, at the row's start. Which joints those are follows from the spans
//! already decoded ([`Schedule`]), so a row sends no joint mask and a joint
//! can switch whenever its own motion does. Joints that do share a knot pay
//! one bit for it: a member's span may be coded as "same as the previous
//! member's". All integers are exp-Golomb coded (see [`crate::bits`]).
//!
//! A row may also carry a shared time law ([`Row::law`], streams with
//! laws) that every member's polynomial runs on, and a joint declared as
//! predicted ([`Predictors`]) may code its block as a residual on a ±1 sum
//! of earlier members' blocks.
//!
//! Decoding is strict and allocation-free: every field is range-checked and
//! an error names the field; nothing panics on any input.
//! [`StreamDecoder`] turns rows into [`Segment`](crate::poly::Segment)s, carrying each joint's end
//! state into its next segment: that carry is what makes the reference
//! continuous at the joint.
//!
//! **Where things are.** `config`: the stream's configuration and the
//! predictor declaration; `atoms`: learned atoms (setup traffic); `start`:
//! the start record; `row`: rows, the member schedule and span codes;
//! `block`: one joint's block of coefficients (or a jerk profile); `law`: a row's time law
//! field; `decode`: blocks to segments and [`StreamDecoder`]. Each record
//! has one `write`, generic over a [`BitSink`](crate::bits::BitSink), and
//! its `bit_len` runs that `write` on a
//! [`BitCounter`](crate::bits::BitCounter), so the two cannot drift.

use crate::bits::BitError;

/// Most joints in one stream.
pub const MAX_JOINTS: usize = 8;

/// Largest step exponent `s` (step = Q·2^−s).
pub const MAX_STEP_EXP: u8 = 7;

/// Largest exp-Golomb order of a block's bubble coefficients in a stream
/// without [`StreamConfig::wide`].
pub const MAX_GOLOMB: u8 = 7;

/// Largest exp-Golomb order of a block's bubble coefficients in a wide
/// stream (a smooth lap's long segments: bubbles of 2¹⁴–2¹⁷ steps).
pub const MAX_WIDE_GOLOMB: u8 = 15;

/// Largest decay code of a block's bubble orders ([`Block::kd`]).
pub const MAX_DECAY: u8 = 3;

/// Largest row duration \[ticks\].
pub const MAX_ROW_TICKS: u32 = 1 << 20;

/// Most bits in one row (128 bytes: a joint's reader buffers at most this
/// much of an unfinished row, which spans at most three segment frames).
/// The encoder never emits a longer row. Plain rows gain little from more
/// room (1920 instead of 480 bits was tried with `mdlg encode --json` on
/// `mdlg gen` trajectories: from 6 % more to 2 % fewer wire bits), but a
/// row with a time law carries a whole move of every joint (the paper's
/// circle: 691 bits), so rows may be 1024 bits long.
pub const MAX_ROW_BITS: u32 = 1024;

/// Bound on any coded coefficient magnitude (keeps decoded values finite and exact in f64).
pub const MAX_COEF_MAGNITUDE: i64 = 1 << 40;

/// Stream-level decoding errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum StreamError {
    /// Truncated or over-long code.
    #[error("bit stream: {0}")]
    Bits(#[from] BitError),
    /// Continuity code 3 is reserved.
    #[error("unknown continuity code {0}")]
    BadContinuity(u8),
    /// Row duration 0 or above [`MAX_ROW_TICKS`].
    #[error("row duration {0} ticks out of range")]
    BadDuration(u64),
    /// Tick period 0 or above 1 s.
    #[error("tick period {0} µs out of range")]
    BadTick(u64),
    /// A coefficient beyond [`MAX_COEF_MAGNITUDE`].
    #[error("coefficient magnitude out of range")]
    CoefficientRange,
    /// The row's joint count does not match the decoder's.
    #[error("stream has {found} joints, decoder holds {expected}")]
    JointCount {
        /// Joints the decoder was configured for.
        expected: usize,
        /// Joints in the stream.
        found: usize,
    },
    /// A row arrived before the start record.
    #[error("row before start record")]
    NotStarted,
    /// A malformed learned-atoms alphabet.
    #[error("malformed learned atoms")]
    BadAtoms,
    /// A block uses learned atoms the decoder does not hold (or holds for
    /// another tag or continuity).
    #[error("block uses learned atoms {0:?} that the decoder does not hold")]
    NoAtoms(Option<u8>),
    /// The row's joints are not those whose segments end at its start.
    #[error("row carries joints {found:#04x}, the schedule expects {expected:#04x}")]
    Members {
        /// Joints (bit j) the decoder's schedule expects.
        expected: u8,
        /// Joints the row carries.
        found: u8,
    },
    /// A time law out of range, or one in a C2 stream (a law's
    /// acceleration jumps at its knots).
    #[error("time law out of range or not allowed")]
    BadLaw,
    /// A malformed predictor table in the start record.
    #[error("malformed joint predictors")]
    BadPredictor,
    /// A jerk-profile block out of range: more than
    /// [`MAX_PHASES`](crate::poly::MAX_PHASES) phases, phases longer than
    /// its segment, a jerk that is not finite and positive, or a profile in
    /// a stream without them.
    #[error("jerk profile out of range")]
    BadProfile,
    /// A jerk-profile block reuses the joint's previous jerk, and the joint
    /// has had no profile block.
    #[error("jerk profile refers to a previous jerk the joint never had")]
    NoJerk,
}

mod atoms;
mod block;
mod config;
mod decode;
mod law;
mod row;
mod start;
#[cfg(test)]
mod tests;

pub use atoms::{LearnedAtoms, ATOM_BUBBLES, MAX_ATOMS, SETUP_LEARNED_ATOMS};
pub use block::{decay_shift, Block, ProfileBlock, MAX_PROFILE_RES, MAX_WARP};
pub use config::{pow2, span_order, Predictors, StreamConfig, NARROW_BUBBLES};
pub use decode::{
    block_segment, predict, profile_segment, usable_atoms, JointDecoder, StreamDecoder,
};
pub use law::law_len;
pub use row::{member_iter, span_len, Row, Schedule};
pub use start::{StartRecord, VELOCITY_SHIFT};
