//! Kinematics and statics of a [`Chain`]: forward kinematics, the geometric
//! Jacobian, inverse kinematics (closed form for the IRB 4600's geometry —
//! an ortho-parallel arm with a spherical wrist — with a damped
//! least-squares polish, or damped least squares alone for other chains),
//! and gravity torques for feed-forward. Plain nalgebra; no Rapier.

use core::f64::consts::PI;
use nalgebra::{Isometry3, Matrix6, Rotation3, UnitQuaternion, Vector3, Vector6};

use crate::model::Chain;

/// Standard gravity [m/s²].
pub const G: f64 = 9.81;

impl Chain {
    /// World pose of `base_link`, `link_1` … `link_6` at joint angles `q`.
    pub fn link_poses(&self, q: &[f64; 6]) -> [Isometry3<f64>; 7] {
        let mut out = [Isometry3::identity(); 7];
        for j in 0..6 {
            let r = UnitQuaternion::from_axis_angle(&self.joints[j].axis, q[j]);
            out[j + 1] = out[j] * self.joints[j].origin * r;
        }
        out
    }

    /// World pose of `flange`.
    pub fn flange(&self, q: &[f64; 6]) -> Isometry3<f64> {
        self.link_poses(q)[6] * self.flange
    }

    /// World pose of `tool0`.
    pub fn tool0(&self, q: &[f64; 6]) -> Isometry3<f64> {
        self.link_poses(q)[6] * self.tool0
    }

    /// World axis and origin of each joint at `q`.
    fn axes(&self, poses: &[Isometry3<f64>; 7]) -> [(Vector3<f64>, Vector3<f64>); 6] {
        core::array::from_fn(|j| {
            let p = poses[j + 1];
            (
                p.rotation * self.joints[j].axis.into_inner(),
                p.translation.vector,
            )
        })
    }

    /// Geometric Jacobian of the `flange` origin: rows 0–2 linear velocity,
    /// 3–5 angular velocity, per joint rate.
    pub fn jacobian(&self, q: &[f64; 6]) -> Matrix6<f64> {
        let poses = self.link_poses(q);
        let p = (poses[6] * self.flange).translation.vector;
        let mut jac = Matrix6::zeros();
        for (j, (z, o)) in self.axes(&poses).iter().enumerate() {
            let v = z.cross(&(p - o));
            jac.fixed_view_mut::<3, 1>(0, j).copy_from(&v);
            jac.fixed_view_mut::<3, 1>(3, j).copy_from(z);
        }
        jac
    }

    /// Torques [N·m] that hold the arm still against gravity at `q`
    /// (`∂V/∂q`, with `V` the links' potential energy), plus a point
    /// `payload` \[kg\] at the `tool0` origin.
    pub fn gravity_torques(&self, q: &[f64; 6], payload: f64) -> [f64; 6] {
        let poses = self.link_poses(q);
        let axes = self.axes(&poses);
        let mut masses: Vec<(f64, Vector3<f64>, usize)> = (1..7)
            .map(|k| {
                let l = &self.links[k];
                (l.mass, poses[k] * nalgebra::Point3::from(l.com), k)
            })
            .map(|(m, c, k)| (m, c.coords, k))
            .collect();
        if payload > 0.0 {
            masses.push((payload, (poses[6] * self.tool0).translation.vector, 6));
        }
        core::array::from_fn(|j| {
            let (z, o) = axes[j];
            masses
                .iter()
                .filter(|&&(_, _, k)| k > j)
                .map(|&(m, c, _)| m * G * z.cross(&(c - o)).z)
                .sum()
        })
    }

    /// Inverse kinematics: joint angles that put `flange` at `target`, the
    /// solution nearest `seed` within the joint limits. `None` if the pose is
    /// out of reach (or every solution breaks a limit).
    pub fn inverse(&self, target: &Isometry3<f64>, seed: &[f64; 6]) -> Option<[f64; 6]> {
        let q = match self.opw() {
            Some(p) => p
                .solutions(&(target * self.flange.inverse()))
                .into_iter()
                .filter_map(|s| self.fit_limits(s, seed))
                .min_by(|a, b| dist(a, seed).total_cmp(&dist(b, seed)))?,
            None => *seed,
        };
        self.polish(target, q)
    }

    /// Brings each angle to the 2π-equivalent nearest `seed` inside limits.
    fn fit_limits(&self, mut q: [f64; 6], seed: &[f64; 6]) -> Option<[f64; 6]> {
        for j in 0..6 {
            let (lo, hi) = (self.joints[j].lower, self.joints[j].upper);
            let k = ((seed[j] - q[j]) / (2.0 * PI)).round();
            let mut best = None::<f64>;
            for d in [-1.0, 0.0, 1.0] {
                let x = q[j] + (k + d) * 2.0 * PI;
                if x >= lo - 1e-12
                    && x <= hi + 1e-12
                    && best.is_none_or(|b| (x - seed[j]).abs() < (b - seed[j]).abs())
                {
                    best = Some(x);
                }
            }
            q[j] = best?;
        }
        Some(q)
    }

    /// Damped least-squares iterations from `q` to `target` (at most 100);
    /// `None` unless position and orientation meet 1e-12 m / rad.
    fn polish(&self, target: &Isometry3<f64>, mut q: [f64; 6]) -> Option<[f64; 6]> {
        for _ in 0..100 {
            let f = self.flange(&q);
            let dp = target.translation.vector - f.translation.vector;
            let dr = (target.rotation * f.rotation.inverse()).scaled_axis();
            if dp.norm() < 1e-13 && dr.norm() < 1e-13 {
                return Some(q);
            }
            let e = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
            let j = self.jacobian(&q);
            let lambda2 = 1e-10;
            // (JᵀJ + λ²I) dq = Jᵀe, factored (Cholesky), never inverted.
            let a = j.transpose() * j + Matrix6::identity() * lambda2;
            let dq = a.cholesky()?.solve(&(j.transpose() * e));
            for k in 0..6 {
                q[k] += dq[k];
            }
        }
        let f = self.flange(&q);
        let ok = (target.translation.vector - f.translation.vector).norm() < 1e-12
            && (target.rotation * f.rotation.inverse()).angle() < 1e-12;
        ok.then_some(q)
    }

    /// The ortho-parallel parameters if this chain has the IRB 4600's
    /// structure (axes z, y, y, x, y, x; origins in the xz-plane; no
    /// rotations).
    fn opw(&self) -> Option<Opw> {
        let axes = [
            Vector3::z(),
            Vector3::y(),
            Vector3::y(),
            Vector3::x(),
            Vector3::y(),
            Vector3::x(),
        ];
        for (j, a) in self.joints.iter().zip(&axes) {
            if (j.axis.into_inner() - a).norm() > 1e-12 || j.origin.rotation.angle() > 1e-12 {
                return None;
            }
            if j.origin.translation.vector.y.abs() > 1e-12 {
                return None;
            }
        }
        let o: Vec<Vector3<f64>> = self
            .joints
            .iter()
            .map(|j| j.origin.translation.vector)
            .collect();
        // Offsets the closed form assumes to be zero.
        if o[0].x.abs() > 1e-12
            || o[1].z.abs() > 1e-12
            || o[2].x.abs() > 1e-12
            || o[4].z.abs() > 1e-12
            || o[5].z.abs() > 1e-12
        {
            return None;
        }
        Some(Opw {
            c1: o[0].z,
            a1: o[1].x,
            c2: o[2].z,
            b4: o[3].z,
            c3: o[3].x + o[4].x,
            c4: o[5].x,
        })
    }
}

fn dist(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Ortho-parallel arm parameters \[m\]: shoulder height c1, shoulder offset
/// a1, lower arm c2, elbow offset b4 (along link_3 z), forearm c3, wrist to
/// flange c4.
#[derive(Debug, Clone, Copy)]
struct Opw {
    c1: f64,
    a1: f64,
    c2: f64,
    b4: f64,
    c3: f64,
    c4: f64,
}

impl Opw {
    /// All (up to 8) solutions for the `link_6` pose `t`.
    fn solutions(&self, t: &Isometry3<f64>) -> Vec<[f64; 6]> {
        let r6 = t.rotation.to_rotation_matrix();
        let w = t.translation.vector - r6 * Vector3::x() * self.c4;
        let l2 = self.c2;
        let l3 = (self.c3 * self.c3 + self.b4 * self.b4).sqrt();
        let phi = self.b4.atan2(self.c3);
        let mut out = Vec::new();
        let q1a = w.y.atan2(w.x);
        for q1 in [q1a, q1a + PI] {
            let r = w.x * q1.cos() + w.y * q1.sin() - self.a1;
            let z = w.z - self.c1;
            let ce = (r * r + z * z - l2 * l2 - l3 * l3) / (2.0 * l2 * l3);
            if !(-1.0..=1.0).contains(&ce) {
                continue;
            }
            for e in [-ce.acos(), ce.acos()] {
                let psi2 = z.atan2(r) - (l3 * e.sin()).atan2(l2 + l3 * e.cos());
                let q2 = PI / 2.0 - psi2;
                let beta = -(psi2 + e);
                let q3 = beta + phi - q2;
                let r03 = Rotation3::from_axis_angle(&Vector3::z_axis(), q1)
                    * Rotation3::from_axis_angle(&Vector3::y_axis(), q2 + q3);
                let m = r03.transpose() * r6;
                // m = Rx(q4) Ry(q5) Rx(q6)
                let s5 = (m[(0, 1)].powi(2) + m[(0, 2)].powi(2)).sqrt();
                let q5 = s5.atan2(m[(0, 0)]);
                if s5 < 1e-9 {
                    // Wrist singularity: only q4 + q6 is defined.
                    let sum = m[(2, 1)].atan2(m[(1, 1)]);
                    out.push([q1, q2, q3, 0.0, q5, sum]);
                    continue;
                }
                let q4 = m[(1, 0)].atan2(-m[(2, 0)]);
                let q6 = m[(0, 1)].atan2(m[(0, 2)]);
                out.push([q1, q2, q3, q4, q5, q6]);
                out.push([q1, q2, q3, q4 + PI, -q5, q6 + PI]);
            }
        }
        out
    }
}
