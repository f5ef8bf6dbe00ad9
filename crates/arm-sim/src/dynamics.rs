//! Forward dynamics of a [`Chain`] by Featherstone's articulated-body
//! algorithm (ABA; *Rigid Body Dynamics Algorithms*, 2008, table 7.1): the
//! joint accelerations `q̈ = M(q)⁻¹ (τ − C(q, q̇) q̇ − g(q))` in three passes
//! over the six links, O(n), without forming or factoring `M`. Plain
//! nalgebra; no Rapier.
//!
//! Spatial vectors are Plücker coordinates in each link's own frame,
//! angular part first: a motion `[ω; v]` with `v` the velocity of the
//! frame's origin, a force `[n; f]` with `n` the moment about it. The
//! transform from link `j` to link `j + 1` is the URDF joint origin then
//! the rotation by `q_j` about the joint axis (the same poses as
//! [`Chain::link_poses`]). Gravity enters as an upward acceleration of the
//! base. A joint's reflected rotor inertia ([`Dynamics::new`]'s
//! `armature`) adds to the joint-space inertia's diagonal, as it does in
//! Rapier's multibody and in Pinocchio.
//!
//! Cost: about 1,700 multiply-adds per call (the articulated inertias'
//! transforms are block products on 3 × 3 matrices, not 6 × 6 products).
//! Checks (`tests/dynamics.rs`): energy is conserved to the integrator's
//! order when no torque acts; [`Chain::gravity_torques`] give `q̈ = 0`;
//! the motion agrees with Rapier's multibody converged in its substeps.

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::model::Chain;

/// A motion vector `[ω; v]` or a force vector `[n; f]` (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Spatial {
    ang: Vector3<f64>,
    lin: Vector3<f64>,
}

impl Spatial {
    const ZERO: Self = Self {
        ang: Vector3::new(0.0, 0.0, 0.0),
        lin: Vector3::new(0.0, 0.0, 0.0),
    };

    fn add(&self, o: &Self) -> Self {
        Self {
            ang: self.ang + o.ang,
            lin: self.lin + o.lin,
        }
    }

    fn scale(&self, k: f64) -> Self {
        Self {
            ang: self.ang * k,
            lin: self.lin * k,
        }
    }

    fn dot(&self, o: &Self) -> f64 {
        self.ang.dot(&o.ang) + self.lin.dot(&o.lin)
    }

    /// `self ×ₘ m`: the motion cross product.
    fn cross_motion(&self, m: &Self) -> Self {
        Self {
            ang: self.ang.cross(&m.ang),
            lin: self.ang.cross(&m.lin) + self.lin.cross(&m.ang),
        }
    }

    /// `self ×* f`: the force cross product.
    fn cross_force(&self, f: &Self) -> Self {
        Self {
            ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin),
            lin: self.ang.cross(&f.lin),
        }
    }
}

/// A symmetric spatial inertia `[[A, B], [Bᵀ, C]]` (`A`, `C` symmetric):
/// the force `[A ω + B v; Bᵀ ω + C v]` of a motion `[ω; v]`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Inertia {
    a: Matrix3<f64>,
    b: Matrix3<f64>,
    c: Matrix3<f64>,
}

impl Inertia {
    /// A rigid body of mass `m`, centre of mass `com` and rotational
    /// inertia `ic` about it, at the frame origin.
    fn rigid(m: f64, com: &Vector3<f64>, ic: &Matrix3<f64>) -> Self {
        let cx = com.cross_matrix();
        Self {
            a: ic + cx * cx.transpose() * m,
            b: cx * m,
            c: Matrix3::identity() * m,
        }
    }

    fn apply(&self, m: &Spatial) -> Spatial {
        Spatial {
            ang: self.a * m.ang + self.b * m.lin,
            lin: self.b.tr_mul(&m.ang) + self.c * m.lin,
        }
    }

    /// `self − u uᵀ / d`.
    fn minus_outer(&self, u: &Spatial, d: f64) -> Self {
        let (ua, ul) = (u.ang / d, u.lin / d);
        Self {
            a: self.a - ua * u.ang.transpose(),
            b: self.b - ua * u.lin.transpose(),
            c: self.c - ul * u.lin.transpose(),
        }
    }
}

/// The transform of motion vectors from a parent link's frame to its
/// child's: `e` takes parent coordinates to child ones, `r` is the child's
/// origin in parent coordinates. `[ω; v] ↦ [E ω; E (v − r × ω)]`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Xform {
    e: Matrix3<f64>,
    r: Vector3<f64>,
}

impl Xform {
    fn motion(&self, m: &Spatial) -> Spatial {
        Spatial {
            ang: self.e * m.ang,
            lin: self.e * (m.lin - self.r.cross(&m.ang)),
        }
    }

    /// A child-frame force in the parent's frame (the transpose of
    /// [`Self::motion`]): `[n; f] ↦ [Eᵀ n + r × Eᵀ f; Eᵀ f]`.
    fn force_to_parent(&self, f: &Spatial) -> Spatial {
        let lin = self.e.tr_mul(&f.lin);
        Spatial {
            ang: self.e.tr_mul(&f.ang) + self.r.cross(&lin),
            lin,
        }
    }

    /// A child-frame inertia in the parent's frame, `Xᵀ I X`, by blocks:
    /// with `I`'s blocks turned into the parent's axes (`A' = EᵀAE`, the
    /// same for `B`, `C`) and `rx = r×`, it is
    /// `[[A' − B' rx + rx B'ᵀ − rx C' rx, B' + rx C'], [·, C']]`.
    fn inertia_to_parent(&self, i: &Inertia) -> Inertia {
        let et = self.e.transpose();
        let a = et * i.a * self.e;
        let b = et * i.b * self.e;
        let c = et * i.c * self.e;
        let rx = self.r.cross_matrix();
        // Bottom-left block of Xᵀ I X is (B' + rx C')ᵀ; top-left
        // A' − B' rx + rx B'ᵀ − rx C' rx.
        let rc = rx * c;
        let b2 = b + rc;
        let a2 = a - b * rx + rx * b.transpose() - rc * rx;
        Inertia {
            a: symmetric(&a2),
            b: b2,
            c: symmetric(&c),
        }
    }
}

/// The mean of `m` and its transpose (rounding keeps the blocks symmetric).
fn symmetric(m: &Matrix3<f64>) -> Matrix3<f64> {
    (m + m.transpose()) * 0.5
}

/// A chain's dynamics: each link's rigid-body inertia, each joint's origin
/// and axis, and the reflected rotor inertias.
#[derive(Debug, Clone, PartialEq)]
pub struct Dynamics {
    origin_rot: [Matrix3<f64>; 6],
    origin_pos: [Vector3<f64>; 6],
    axis: [nalgebra::Unit<Vector3<f64>>; 6],
    inertia: [Inertia; 6],
    armature: [f64; 6],
    /// World-frame gravity as an upward acceleration of the base [m/s²].
    lift: f64,
    /// Link masses and centres of mass, for [`Self::energy`].
    mass: [(f64, Vector3<f64>); 6],
}

impl Dynamics {
    /// `chain`'s dynamics under gravity `g` [m/s²] along −z, with
    /// `armature[j]` [kg·m²] added to joint `j`'s inertia.
    ///
    /// # Panics
    /// If `chain` has fewer than six joints or seven links (a [`Chain`]
    /// read by [`Chain::from_urdf`] has them). A joint that moves no inertia
    /// at all (massless links beyond it and no armature) has no defined
    /// acceleration: it comes out NaN.
    pub fn new(chain: &Chain, g: f64, armature: [f64; 6]) -> Self {
        let j = |k: usize| &chain.joints[k];
        let l = |k: usize| &chain.links[k + 1];
        Self {
            origin_rot: core::array::from_fn(|k| {
                *j(k).origin.rotation.to_rotation_matrix().matrix()
            }),
            origin_pos: core::array::from_fn(|k| j(k).origin.translation.vector),
            axis: core::array::from_fn(|k| j(k).axis),
            inertia: core::array::from_fn(|k| Inertia::rigid(l(k).mass, &l(k).com, &l(k).inertia)),
            armature,
            lift: g,
            mass: core::array::from_fn(|k| (l(k).mass, l(k).com)),
        }
    }

    /// Link `k + 1`'s transform from link `k` at joint angle `q`.
    fn xform(&self, k: usize, q: f64) -> Xform {
        let r = self.origin_rot[k] * Rotation3::from_axis_angle(&self.axis[k], q).matrix();
        Xform {
            e: r.transpose(),
            r: self.origin_pos[k],
        }
    }

    /// Joint accelerations [rad/s²] at positions `q`, velocities `qd` and
    /// joint torques `tau` (the articulated-body algorithm).
    pub fn acceleration(&self, q: &[f64; 6], qd: &[f64; 6], tau: &[f64; 6]) -> [f64; 6] {
        let x: [Xform; 6] = core::array::from_fn(|k| self.xform(k, q[k]));
        let s: [Spatial; 6] = core::array::from_fn(|k| Spatial {
            ang: self.axis[k].into_inner(),
            lin: Vector3::zeros(),
        });
        // Pass 1, base to tip: velocities, velocity-product accelerations
        // and bias forces.
        let mut v = [Spatial::ZERO; 6];
        let mut c = [Spatial::ZERO; 6];
        let mut ia = self.inertia;
        let mut pa = [Spatial::ZERO; 6];
        for k in 0..6 {
            let vj = s[k].scale(qd[k]);
            let vp = if k == 0 {
                Spatial::ZERO
            } else {
                x[k].motion(&v[k - 1])
            };
            v[k] = vp.add(&vj);
            c[k] = v[k].cross_motion(&vj);
            pa[k] = v[k].cross_force(&self.inertia[k].apply(&v[k]));
        }
        // Pass 2, tip to base: articulated inertias and bias forces.
        let mut u = [Spatial::ZERO; 6];
        let mut d = [0.0; 6];
        let mut uu = [0.0; 6];
        for k in (0..6).rev() {
            u[k] = ia[k].apply(&s[k]);
            d[k] = s[k].dot(&u[k]) + self.armature[k];
            uu[k] = tau[k] - s[k].dot(&pa[k]);
            if k > 0 {
                let iak = ia[k].minus_outer(&u[k], d[k]);
                let pak = pa[k].add(&iak.apply(&c[k])).add(&u[k].scale(uu[k] / d[k]));
                let ip = x[k].inertia_to_parent(&iak);
                let p = x[k].force_to_parent(&pak);
                let parent = &mut ia[k - 1];
                parent.a += ip.a;
                parent.b += ip.b;
                parent.c += ip.c;
                pa[k - 1] = pa[k - 1].add(&p);
            }
        }
        // Pass 3, base to tip: accelerations (the base accelerates up at g).
        let base = Spatial {
            ang: Vector3::zeros(),
            lin: Vector3::new(0.0, 0.0, self.lift),
        };
        let mut a = base;
        let mut qdd = [0.0; 6];
        for k in 0..6 {
            let ap = x[k].motion(&a).add(&c[k]);
            qdd[k] = (uu[k] - u[k].dot(&ap)) / d[k];
            a = ap.add(&s[k].scale(qdd[k]));
        }
        qdd
    }

    /// Kinetic plus potential energy \[J\] at `q`, `qd` (potential zero at
    /// the base's height; the rotors' `½ armature q̇²` included).
    pub fn energy(&self, q: &[f64; 6], qd: &[f64; 6]) -> f64 {
        let mut v = Spatial::ZERO;
        let (mut rot, mut pos) = (Matrix3::identity(), Vector3::zeros());
        let mut e = 0.0;
        for k in 0..6 {
            let x = self.xform(k, q[k]);
            v = x.motion(&v).add(&Spatial {
                ang: self.axis[k].into_inner() * qd[k],
                lin: Vector3::zeros(),
            });
            // The link's pose in the world, for its centre's height.
            pos += rot * x.r;
            rot *= x.e.transpose();
            let (m, com) = &self.mass[k];
            e += 0.5 * v.dot(&self.inertia[k].apply(&v));
            e += 0.5 * self.armature[k] * qd[k] * qd[k];
            e += m * self.lift * (pos + rot * com).z;
        }
        e
    }
}
