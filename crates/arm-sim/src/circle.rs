//! The paper's experiment as a trajectory generator: a horizontal circle
//! traced by the flange with the tool pointing straight down, so that axes
//! 4 and 6 stay at zero, starting and ending at rest.
//!
//! Time law: the angle along the circle follows a quintic (minimum-jerk)
//! profile `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵` of normalised time τ = t/T, so
//! velocity and acceleration are zero at both ends and the acceleration is
//! continuous (peak tangential speed 1.875 · 2πr / T).

use core::f64::consts::PI;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::model::Chain;

/// Circle settings. Defaults: the paper's run (PVT5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    /// Centre \[m\] (default (1.2365, 0, 0.8248)).
    pub centre: Vector3<f64>,
    /// Radius \[m\] (default 0.4217).
    pub radius: f64,
    /// Duration \[s\] (default 12.95).
    pub duration: f64,
    /// Sample period \[s\] (default 1 ms).
    pub dt: f64,
}

impl Default for Circle {
    fn default() -> Self {
        Self {
            centre: Vector3::new(1.2365, 0.0, 0.8248),
            radius: 0.4217,
            duration: 12.95,
            dt: 1e-3,
        }
    }
}

/// Why a circle cannot be generated.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CircleError {
    /// Radius, duration or period not positive and finite.
    #[error("radius, duration and period must be positive")]
    BadParameter,
    /// A point of the circle is out of reach or breaks a joint limit.
    #[error("point at t = {t} s is out of reach")]
    Unreachable {
        /// Time \[s\].
        t: f64,
    },
}

/// A sampled joint trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct JointPath {
    /// Sample times \[s\].
    pub t: Vec<f64>,
    /// Joint angles per sample \[rad\].
    pub q: Vec<[f64; 6]>,
}

impl Circle {
    /// Angle along the circle at time `t` \[rad\], from the near point
    /// (closest to the base), counter-clockwise seen from above.
    pub fn angle(&self, t: f64) -> f64 {
        let tau = (t / self.duration).clamp(0.0, 1.0);
        let s = tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
        PI + 2.0 * PI * s
    }

    /// The flange pose at time `t`: on the circle, tool (flange x) pointing
    /// down, flange y along the arm's plane normal.
    pub fn pose(&self, t: f64) -> Isometry3<f64> {
        let a = self.angle(t);
        let p = self.centre + self.radius * Vector3::new(a.cos(), a.sin(), 0.0);
        // Axis 1 turns towards the wrist centre, directly above the flange.
        let q1 = p.y.atan2(p.x);
        let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), q1)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), PI / 2.0);
        Isometry3::from_parts(Translation3::from(p), r)
    }

    /// Samples the circle every `dt` from 0 to the duration (both included)
    /// and solves each pose, seeded by the previous one (the first by the
    /// paper's start pose [0, −30, 60, 0, 60, 0]°).
    pub fn generate(&self, arm: &Chain) -> Result<JointPath, CircleError> {
        let ok = |x: f64| x.is_finite() && x > 0.0;
        if !(ok(self.radius) && ok(self.duration) && ok(self.dt)) {
            return Err(CircleError::BadParameter);
        }
        let n = (self.duration / self.dt).round() as usize;
        let mut seed = START_POSE_DEG.map(f64::to_radians);
        let mut out = JointPath {
            t: Vec::with_capacity(n + 1),
            q: Vec::with_capacity(n + 1),
        };
        for k in 0..=n {
            let t = (k as f64 * self.dt).min(self.duration);
            let q = arm
                .inverse(&self.pose(t), &seed)
                .ok_or(CircleError::Unreachable { t })?;
            out.t.push(t);
            out.q.push(q);
            seed = q;
        }
        Ok(out)
    }
}

/// The paper's start and end pose \[deg\].
pub const START_POSE_DEG: [f64; 6] = [0.0, -30.0, 60.0, 0.0, 60.0, 0.0];
