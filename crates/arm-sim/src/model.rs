//! The arm as a serial chain read from a URDF: six revolute joints from
//! `base_link` to `link_6`, each link's inertia, and the fixed `flange` and
//! `tool0` frames. Nothing here knows about Rapier.

use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};

/// URDF problems, each naming what is wrong.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The XML does not parse as URDF.
    #[error("URDF: {0}")]
    Urdf(String),
    /// The file could not be read.
    #[error("reading {path}: {source}")]
    Io {
        /// Path.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// A link the chain needs is missing.
    #[error("no link named {0}")]
    MissingLink(String),
    /// The chain from `base_link` does not have exactly six revolute joints
    /// before `link_6`, or branches.
    #[error("not a six-joint serial chain: {0}")]
    NotSerial(String),
    /// A number is not finite, a mass not positive, an axis zero, a limit
    /// range empty.
    #[error("joint or link {name}: {what}")]
    BadValue {
        /// Element.
        name: String,
        /// Problem.
        what: &'static str,
    },
}

/// A revolute joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Name (`joint_1` …).
    pub name: String,
    /// Child frame relative to the parent at q = 0.
    pub origin: Isometry3<f64>,
    /// Axis in the child (= joint) frame, unit.
    pub axis: Unit<Vector3<f64>>,
    /// Lower limit \[rad\].
    pub lower: f64,
    /// Upper limit \[rad\].
    pub upper: f64,
    /// Speed limit [rad/s].
    pub velocity: f64,
    /// Torque limit [N·m].
    pub effort: f64,
}

/// A link's inertia.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// Name.
    pub name: String,
    /// Mass \[kg\].
    pub mass: f64,
    /// Centre of mass in the link frame \[m\].
    pub com: Vector3<f64>,
    /// Inertia about the centre of mass, in the link frame [kg·m²].
    pub inertia: Matrix3<f64>,
}

/// The serial chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// Robot name.
    pub name: String,
    /// `joints[j]` moves `links[j + 1]` relative to `links[j]`.
    pub joints: Vec<Joint>,
    /// `base_link`, `link_1` … `link_6`.
    pub links: Vec<Link>,
    /// `link_6` → `flange`.
    pub flange: Isometry3<f64>,
    /// `link_6` → `tool0`.
    pub tool0: Isometry3<f64>,
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let r = UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]);
    Isometry3::from_parts(Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]), r)
}

fn finite(name: &str, v: &[f64]) -> Result<(), ModelError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(ModelError::BadValue {
            name: name.into(),
            what: "non-finite number",
        })
    }
}

impl Chain {
    /// Reads a URDF file.
    pub fn from_file(path: impl AsRef<std::path::Path>) -> Result<Self, ModelError> {
        let p = path.as_ref();
        let text = std::fs::read_to_string(p).map_err(|source| ModelError::Io {
            path: p.display().to_string(),
            source,
        })?;
        Self::from_urdf(&text)
    }

    /// Parses URDF text: the revolute chain from `base_link`, then fixed
    /// joints to `flange` and `tool0` (identity if absent).
    pub fn from_urdf(text: &str) -> Result<Self, ModelError> {
        let robot = urdf_rs::read_from_string(text).map_err(|e| ModelError::Urdf(e.to_string()))?;
        let link = |name: &str| link_of(&robot, name);
        let mut links = vec![link("base_link")?];
        let mut joints = Vec::new();
        let mut current = "base_link".to_string();
        while joints.len() < 6 {
            let next: Vec<_> = robot
                .joints
                .iter()
                .filter(|j| {
                    j.parent.link == current
                        && matches!(
                            j.joint_type,
                            urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous
                        )
                })
                .collect();
            let [j] = next.as_slice() else {
                return Err(ModelError::NotSerial(format!(
                    "{} revolute joints leave {current}",
                    next.len()
                )));
            };
            joints.push(joint_of(j)?);
            current = j.child.link.clone();
            links.push(link(&current)?);
        }
        Ok(Self {
            name: robot.name.clone(),
            flange: fixed_below(&robot, &current, "flange"),
            tool0: fixed_below(&robot, &current, "tool0"),
            joints,
            links,
        })
    }

    /// The default arm: IRB 4600-40/2.55 (`assets/irb4600/irb4600_40_255.urdf`).
    pub fn irb4600_40_255() -> Self {
        Self::from_urdf(include_str!("../../../assets/irb4600/irb4600_40_255.urdf"))
            .expect("the shipped URDF parses")
    }

    /// IRB 4600-60/2.05 (`assets/irb4600/irb4600_60_205.urdf`).
    pub fn irb4600_60_205() -> Self {
        Self::from_urdf(include_str!("../../../assets/irb4600/irb4600_60_205.urdf"))
            .expect("the shipped URDF parses")
    }

    /// Whether `q` is inside every joint's limits.
    pub fn within_limits(&self, q: &[f64; 6]) -> bool {
        self.joints
            .iter()
            .zip(q)
            .all(|(j, &x)| x >= j.lower && x <= j.upper)
    }
}
/// The link `name` of `robot`, its inertia turned into the link frame.
fn link_of(robot: &urdf_rs::Robot, name: &str) -> Result<Link, ModelError> {
    let l = robot
        .links
        .iter()
        .find(|l| l.name == name)
        .ok_or_else(|| ModelError::MissingLink(name.into()))?;
    let i = &l.inertial;
    let iner = &i.inertia;
    finite(
        name,
        &[
            i.mass.value,
            iner.ixx,
            iner.iyy,
            iner.izz,
            iner.ixy,
            iner.ixz,
            iner.iyz,
        ],
    )?;
    finite(name, &i.origin.xyz.0)?;
    finite(name, &i.origin.rpy.0)?;
    if i.mass.value <= 0.0 {
        return Err(ModelError::BadValue {
            name: name.into(),
            what: "mass must be positive",
        });
    }
    let local = Matrix3::new(
        iner.ixx, iner.ixy, iner.ixz, iner.ixy, iner.iyy, iner.iyz, iner.ixz, iner.iyz, iner.izz,
    );
    let o = pose(&i.origin);
    let r = o.rotation.to_rotation_matrix();
    Ok(Link {
        name: name.into(),
        mass: i.mass.value,
        com: o.translation.vector,
        inertia: r.matrix() * local * r.matrix().transpose(),
    })
}

/// A revolute (or continuous) joint, its values checked.
fn joint_of(j: &urdf_rs::Joint) -> Result<Joint, ModelError> {
    finite(&j.name, &j.origin.xyz.0)?;
    finite(&j.name, &j.origin.rpy.0)?;
    finite(&j.name, &j.axis.xyz.0)?;
    let axis = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
    let axis = Unit::try_new(axis, 1e-9).ok_or_else(|| ModelError::BadValue {
        name: j.name.clone(),
        what: "zero axis",
    })?;
    let (lower, upper) = match j.joint_type {
        urdf_rs::JointType::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
        _ => (j.limit.lower, j.limit.upper),
    };
    if lower.is_nan() || upper.is_nan() || lower > upper {
        return Err(ModelError::BadValue {
            name: j.name.clone(),
            what: "empty limit range",
        });
    }
    Ok(Joint {
        name: j.name.clone(),
        origin: pose(&j.origin),
        axis,
        lower,
        upper,
        velocity: j.limit.velocity,
        effort: j.limit.effort,
    })
}

/// The pose of `target` in the frame of `last` (the chain's last link)
/// through fixed joints; identity if `target` is not below it.
fn fixed_below(robot: &urdf_rs::Robot, last: &str, target: &str) -> Isometry3<f64> {
    let mut chain = Vec::new();
    let mut name = target.to_string();
    while name != last {
        let Some(j) = robot
            .joints
            .iter()
            .find(|j| j.child.link == name && matches!(j.joint_type, urdf_rs::JointType::Fixed))
        else {
            return Isometry3::identity();
        };
        chain.push(pose(&j.origin));
        name = j.parent.link.clone();
    }
    chain
        .iter()
        .rev()
        .fold(Isometry3::identity(), |acc, p| acc * p)
}
