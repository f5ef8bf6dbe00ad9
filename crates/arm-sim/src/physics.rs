//! The arm moved only by joint torques under gravity, stepped at a fixed
//! period: by default the chain's own forward dynamics
//! ([`crate::dynamics`], Featherstone's articulated-body algorithm)
//! integrated by classical Runge–Kutta, or as a Rapier multibody in reduced
//! coordinates ([`Engine::Rapier`]), the reference it is checked against.
//!
//! Each Rapier link is a dynamic body with the URDF's mass, centre of mass
//! and inertia (no colliders: the arm touches nothing, and self-contacts of
//! a multibody are off); each joint a revolute multibody joint at the URDF
//! origin. A joint torque τ is applied as +τ·axis on the child link and
//! −τ·axis on the parent, which the multibody maps to exactly τ on that
//! joint's coordinate and nothing on the others. Rapier's default joint
//! damping is removed (friction belongs to the drive model); the drives'
//! reflected rotor inertia is Rapier's per-joint armature, and the same
//! diagonal term in the articulated-body algorithm.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use rapier3d::prelude::*;

use crate::dynamics::Dynamics;
use crate::model::Chain;

/// What steps the arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Engine {
    /// The chain's articulated-body dynamics ([`Dynamics`]) under classical
    /// fourth-order Runge–Kutta over each step, the torques held: four
    /// evaluations a step. Rapier's multibody converges onto its motion as
    /// 1/substeps: the arm falling freely for 0.5 s (2.34 rad) from the
    /// circle's start pose ends 4.96·10⁻³, 1.25·10⁻³, 3.1·10⁻⁴ and
    /// 7.8·10⁻⁵ rad from it with 1, 4, 16 and 64 substeps, and its energy
    /// drifts by 2.4·10⁻⁹ of the 3,055 J it exchanges in 1 s
    /// (`tests/dynamics.rs`). The default.
    #[default]
    Articulated,
    /// Rapier's reduced-coordinate multibody, a first-order step.
    Rapier {
        /// Solver substeps per step (Rapier's `num_solver_iterations`,
        /// whose own default is 4, for stacks of contacts; 0 counts as 1).
        /// [`Engine::RAPIER`] takes 1: the arm has no contacts and its
        /// reduced-coordinate multibody needs no constraint iterations. An
        /// arm falling freely (2.3 rad in 0.5 s) ends 0.2 % of its motion
        /// from the converged one with one substep, 0.04 % with four
        /// (`tests/arm.rs`); held by its servos on the circle, the
        /// tool-path figures move by 0.04 µm at most, for a quarter of the
        /// cost (`throughput/arm`: 11 µs a step, 41–47 µs with four).
        substeps: usize,
    },
}

impl Engine {
    /// Rapier's multibody with one solver substep.
    pub const RAPIER: Self = Self::Rapier { substeps: 1 };
}

/// Simulation settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmConfig {
    /// Step \[s\]. Default 1 ms.
    pub dt: f64,
    /// Gravity along −z [m/s²]. Default 9.81.
    pub gravity: f64,
    /// Extra inertia on each joint coordinate [kg·m²] (reflected rotors).
    /// Default 0.
    pub armature: [f64; 6],
    /// What steps the arm. Default [`Engine::Articulated`].
    pub engine: Engine,
}

impl Default for ArmConfig {
    fn default() -> Self {
        Self {
            dt: 1e-3,
            gravity: crate::kinematics::G,
            armature: [0.0; 6],
            engine: Engine::Articulated,
        }
    }
}

/// Joint positions \[rad\] and velocities [rad/s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmState {
    /// Positions \[rad\].
    pub q: [f64; 6],
    /// Velocities [rad/s].
    pub v: [f64; 6],
}

/// The simulated arm.
#[derive(Debug)]
pub struct Arm {
    engine: Stepper,
    dt: f64,
    time: f64,
}

/// An [`Engine`] and its state (both boxed: a few kB each).
#[derive(Debug)]
enum Stepper {
    Articulated(Box<Articulated>),
    Rapier(Box<RapierArm>),
}

/// [`Engine::Articulated`]: the chain's dynamics and the joint state.
#[derive(Debug)]
struct Articulated {
    dynamics: Dynamics,
    chain: Chain,
    q: [f64; 6],
    v: [f64; 6],
}

impl Articulated {
    /// One classical Runge–Kutta step of `dt` with `tau` held.
    fn step(&mut self, tau: &[f64; 6], dt: f64) {
        let f = |q: &[f64; 6], v: &[f64; 6]| self.dynamics.acceleration(q, v, tau);
        let along = |x: &[f64; 6], d: &[f64; 6], h: f64| -> [f64; 6] {
            core::array::from_fn(|j| x[j] + h * d[j])
        };
        let (q, v) = (self.q, self.v);
        let a1 = f(&q, &v);
        let (q2, v2) = (along(&q, &v, dt / 2.0), along(&v, &a1, dt / 2.0));
        let a2 = f(&q2, &v2);
        let (q3, v3) = (along(&q, &v2, dt / 2.0), along(&v, &a2, dt / 2.0));
        let a3 = f(&q3, &v3);
        let (q4, v4) = (along(&q, &v3, dt), along(&v, &a3, dt));
        let a4 = f(&q4, &v4);
        for j in 0..6 {
            self.q[j] += dt / 6.0 * (v[j] + 2.0 * (v2[j] + v3[j]) + v4[j]);
            self.v[j] += dt / 6.0 * (a1[j] + 2.0 * (a2[j] + a3[j]) + a4[j]);
        }
    }
}

/// [`Engine::Rapier`]: the multibody and its handles.
struct RapierArm {
    world: PhysicsWorld,
    links: [RigidBodyHandle; 7],
    joints: [MultibodyJointHandle; 6],
    axes: [Vector; 6],
}

impl core::fmt::Debug for RapierArm {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("RapierArm").finish_non_exhaustive()
    }
}

fn vec3(v: &nalgebra::Vector3<f64>) -> Vector {
    Vector::new(v.x, v.y, v.z)
}

fn to_pose(p: &Isometry3<f64>) -> Pose {
    let q = p.rotation.quaternion();
    Pose::from_parts(
        vec3(&p.translation.vector),
        Rotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

fn from_pose(p: &Pose) -> Isometry3<f64> {
    let t = p.translation;
    let r = p.rotation;
    Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::from_quaternion(Quaternion::new(r.w, r.x, r.y, r.z)),
    )
}

impl Arm {
    /// Builds the arm of `chain` at rest at joint angles `q0`.
    pub fn new(chain: &Chain, q0: &[f64; 6], cfg: ArmConfig) -> Self {
        let engine = match cfg.engine {
            Engine::Articulated => Stepper::Articulated(Box::new(Articulated {
                dynamics: Dynamics::new(chain, cfg.gravity, cfg.armature),
                chain: chain.clone(),
                q: *q0,
                v: [0.0; 6],
            })),
            Engine::Rapier { substeps } => {
                Stepper::Rapier(Box::new(RapierArm::new(chain, q0, cfg, substeps)))
            }
        };
        Self {
            engine,
            dt: cfg.dt,
            time: 0.0,
        }
    }

    /// Simulated time \[s\].
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Joint positions and velocities.
    pub fn state(&self) -> ArmState {
        match &self.engine {
            Stepper::Articulated(a) => ArmState { q: a.q, v: a.v },
            Stepper::Rapier(r) => r.state(),
        }
    }

    /// World poses of `base_link` … `link_6`.
    pub fn link_poses(&self) -> [Isometry3<f64>; 7] {
        match &self.engine {
            Stepper::Articulated(a) => a.chain.link_poses(&a.q),
            Stepper::Rapier(r) => r.link_poses(),
        }
    }

    /// Applies joint torques `tau` [N·m] for one step and returns the new
    /// state. A non-finite torque counts as 0.
    pub fn step(&mut self, tau: &[f64; 6]) -> ArmState {
        let tau = tau.map(|t| if t.is_finite() { t } else { 0.0 });
        match &mut self.engine {
            Stepper::Articulated(a) => a.step(&tau, self.dt),
            Stepper::Rapier(r) => r.step(&tau),
        }
        self.time += self.dt;
        self.state()
    }
}

impl RapierArm {
    fn new(chain: &Chain, q0: &[f64; 6], cfg: ArmConfig, substeps: usize) -> Self {
        let mut world = PhysicsWorld::new();
        world.gravity = Vector::new(0.0, 0.0, -cfg.gravity);
        world.integration_parameters.dt = cfg.dt;
        world.integration_parameters.num_solver_iterations = substeps.max(1);
        let zero = chain.link_poses(&[0.0; 6]);
        let mut links = Vec::with_capacity(7);
        for (k, l) in chain.links.iter().enumerate() {
            let d = l.inertia;
            let mprops = MassProperties::new(
                vec3(&l.com),
                l.mass,
                Vector::new(d[(0, 0)], d[(1, 1)], d[(2, 2)]),
            );
            let b = if k == 0 {
                RigidBodyBuilder::fixed()
            } else {
                RigidBodyBuilder::dynamic()
            }
            .pose(to_pose(&zero[k]))
            .additional_mass_properties(mprops)
            .can_sleep(false)
            .build();
            links.push(world.bodies.insert(b));
        }
        let mut joints = Vec::with_capacity(6);
        for (j, jt) in chain.joints.iter().enumerate() {
            // The joint frames' x axes carry the joint axis; the URDF origins
            // here have no rotation (checked by the Rapier-vs-kinematics
            // test), so the axis reads the same in parent and child.
            let axis = vec3(&jt.axis.into_inner());
            let data = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
                .local_frame1(to_pose(&jt.origin))
                .local_frame2(Pose::IDENTITY)
                .local_axis1(axis)
                .local_axis2(axis)
                .contacts_enabled(false)
                .build();
            let h = world
                .multibody_joints
                .insert(links[j], links[j + 1], data, true)
                .expect("a serial chain makes one multibody");
            joints.push(h);
        }
        let links: [RigidBodyHandle; 7] = links.try_into().expect("seven links");
        let joints: [MultibodyJointHandle; 6] = joints.try_into().expect("six joints");
        let axes = core::array::from_fn(|j| vec3(&chain.joints[j].axis.into_inner()));
        let mut arm = Self {
            world,
            links,
            joints,
            axes,
        };
        {
            let (mb, _) = arm
                .world
                .multibody_joints
                .get_mut(arm.joints[0])
                .expect("joint 1");
            // Settle the root (fixed: no coordinates) before indexing the
            // joint coordinates.
            mb.forward_kinematics(&arm.world.bodies, true);
            assert_eq!(mb.ndofs(), 6, "six joint coordinates");
            mb.damping_mut().fill(0.0);
            for j in 0..6 {
                mb.armature_mut()[j] = cfg.armature[j];
            }
            mb.apply_displacements(q0);
            mb.forward_kinematics(&arm.world.bodies, false);
            mb.update_rigid_bodies(&mut arm.world.bodies, true);
        }
        arm
    }

    fn state(&self) -> ArmState {
        let mut s = ArmState {
            q: [0.0; 6],
            v: [0.0; 6],
        };
        for j in 0..6 {
            if let Some((mb, id)) = self.world.multibody_joints.get(self.joints[j]) {
                if let Some(link) = mb.link(id) {
                    s.q[j] = link.joint().coords()[3];
                    s.v[j] = mb.joint_velocity(link)[0];
                }
            }
        }
        s
    }

    /// World poses of `base_link` … `link_6` as Rapier holds them.
    fn link_poses(&self) -> [Isometry3<f64>; 7] {
        core::array::from_fn(|k| from_pose(self.world.bodies[self.links[k]].position()))
    }

    fn step(&mut self, tau: &[f64; 6]) {
        for k in 0..7 {
            self.world.bodies[self.links[k]].reset_torques(false);
        }
        for j in 0..6 {
            let rot = self.world.bodies[self.links[j + 1]].position().rotation;
            let w = rot * self.axes[j] * tau[j];
            self.world.bodies[self.links[j + 1]].add_torque(w, false);
            self.world.bodies[self.links[j]].add_torque(-w, false);
        }
        self.world.step();
    }
}
