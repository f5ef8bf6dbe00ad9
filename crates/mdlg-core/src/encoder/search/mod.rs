//! The row searches. Each is a set of [`Session`](super::session::Session)
//! methods that ends in [`super::fit::Fitter`], so every block they emit
//! has passed its check.
//!
//! - `shared`: shared knots, rows of growing length
//!   ([`Spans::Shared`](super::Spans::Shared));
//! - `per_joint`: per-joint spans, each member joint in turn, judged with
//!   the segment that would follow ([`Spans::PerJoint`](super::Spans::PerJoint));
//! - `fast`: a local search from the previous row's span
//!   ([`Effort::Fast`](super::Effort::Fast));
//! - `law`: rows on a shared time law, with the short lead-in rows that
//!   bring the joints into the law's start state.

mod fast;
mod law;
mod per_joint;
mod shared;

/// Longest plain row the encoder emits (a law row may take up to
/// [`crate::stream::MAX_ROW_BITS`]): longer plain rows were measured not to
/// pay (see there), and the fast search's chains of rows are tuned to it.
pub(super) const PLAIN_ROW_BITS: u32 = 480;

impl super::session::Session {
    /// The longest plain row at the current tick: [`PLAIN_ROW_BITS`], but
    /// the first row may fill [`crate::stream::MAX_ROW_BITS`]. Every joint
    /// starts a segment there, so a 480-bit first row forces short first
    /// segments on all of them: a smooth lap's joints then pay for two
    /// long segments each instead of one.
    pub(in crate::encoder) fn row_budget(&self) -> u32 {
        if self.tick() == 0 {
            crate::stream::MAX_ROW_BITS
        } else {
            PLAIN_ROW_BITS
        }
    }
}
