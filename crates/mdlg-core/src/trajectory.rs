//! Sampled joint trajectories: `N` joints sampled at strictly increasing times.
//!
//! [`Trajectory`] is the input of every encoder in this crate. Its invariants
//! are checked once, in [`Trajectory::new`]: at least 3 samples, at least one
//! joint, every joint as long as the time vector, every value finite, time
//! strictly increasing. Code that holds a `Trajectory` never re-checks them.

use alloc::vec::Vec;

/// Why a set of samples is not a valid [`Trajectory`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum TrajectoryError {
    /// Fewer than 3 samples (segmentation needs a second difference).
    #[error("a trajectory needs at least 3 samples, found {found}")]
    TooFewSamples {
        /// Samples found.
        found: usize,
    },
    /// No joint columns at all.
    #[error("a trajectory needs at least one joint")]
    NoJoints,
    /// A joint has a different number of samples than the time vector.
    #[error("joint {joint} has {found} samples, the time vector has {expected}")]
    LengthMismatch {
        /// Joint index, from 0.
        joint: usize,
        /// Samples in the time vector.
        expected: usize,
        /// Samples in this joint.
        found: usize,
    },
    /// A NaN or infinite value. `column` 0 is time, `j + 1` is joint `j`.
    #[error("sample {sample}, column {column}: value is NaN or infinite")]
    NonFinite {
        /// Sample index, from 0.
        sample: usize,
        /// Column: 0 for time, `j + 1` for joint `j`.
        column: usize,
    },
    /// `t[sample] <= t[sample - 1]`.
    #[error("sample {sample}: time does not increase")]
    TimeNotIncreasing {
        /// Sample index, from 0.
        sample: usize,
    },
}

/// `N` joint positions \[rad\] sampled at strictly increasing times \[s\].
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    t: Vec<f64>,
    q: Vec<Vec<f64>>,
}

impl Trajectory {
    /// Checks the invariants listed in the module docs. `q[j][k]` is joint `j`
    /// at time `t[k]`.
    pub fn new(t: Vec<f64>, q: Vec<Vec<f64>>) -> Result<Self, TrajectoryError> {
        if t.len() < 3 {
            return Err(TrajectoryError::TooFewSamples { found: t.len() });
        }
        if q.is_empty() {
            return Err(TrajectoryError::NoJoints);
        }
        for (joint, col) in q.iter().enumerate() {
            if col.len() != t.len() {
                return Err(TrajectoryError::LengthMismatch {
                    joint,
                    expected: t.len(),
                    found: col.len(),
                });
            }
        }
        for (k, &tk) in t.iter().enumerate() {
            if !tk.is_finite() {
                return Err(TrajectoryError::NonFinite {
                    sample: k,
                    column: 0,
                });
            }
            if k > 0 && tk <= t[k - 1] {
                return Err(TrajectoryError::TimeNotIncreasing { sample: k });
            }
        }
        for (j, col) in q.iter().enumerate() {
            if let Some(k) = col.iter().position(|v| !v.is_finite()) {
                return Err(TrajectoryError::NonFinite {
                    sample: k,
                    column: j + 1,
                });
            }
        }
        Ok(Self { t, q })
    }

    /// Sample times \[s\].
    pub fn times(&self) -> &[f64] {
        &self.t
    }

    /// Positions of joint `j` \[rad\], one per sample. Panics if `j >= joints()`.
    pub fn joint(&self, j: usize) -> &[f64] {
        &self.q[j]
    }

    /// All joints' positions: `columns()[j][k]` is joint `j` at sample `k`.
    pub fn columns(&self) -> &[Vec<f64>] {
        &self.q
    }

    /// Number of joints.
    pub fn joints(&self) -> usize {
        self.q.len()
    }

    /// Number of samples (at least 3).
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Always false: a trajectory has at least 3 samples.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// `t[last] - t[0]` \[s\].
    pub fn duration(&self) -> f64 {
        self.t[self.t.len() - 1] - self.t[0]
    }

    /// Mean sample interval \[s\].
    pub fn mean_dt(&self) -> f64 {
        self.duration() / (self.t.len() - 1) as f64
    }

    /// True for joints that never move by more than `threshold` \[rad\] from
    /// their first sample.
    pub fn is_still(&self, j: usize, threshold: f64) -> bool {
        let q0 = self.q[j][0];
        self.q[j]
            .iter()
            .all(|v| crate::math::abs(v - q0) <= threshold)
    }
}
