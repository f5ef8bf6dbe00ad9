//! Kinematics against the check values, inverse kinematics round trips, the
//! circle generator, the paper's data, and Rapier against the kinematics.

use arm_sim::kinematics::G;
use arm_sim::{Arm, ArmConfig, Chain, Circle};
use nalgebra::Vector3;

/// The Rapier engine (these tests check Rapier against the kinematics;
/// `tests/dynamics.rs` checks the articulated-body engine).
const RAPIER: ArmConfig = ArmConfig {
    dt: 1e-3,
    gravity: G,
    armature: [0.0; 6],
    engine: arm_sim::Engine::RAPIER,
};

fn deg(q: [f64; 6]) -> [f64; 6] {
    q.map(f64::to_radians)
}

#[test]
fn forward_kinematics_gives_the_check_values() {
    let a = Chain::irb4600_40_255();
    let b = Chain::irb4600_60_205();
    let close = |p: nalgebra::Isometry3<f64>, x: [f64; 3], tol: f64| {
        let d = (p.translation.vector - Vector3::from(x)).norm();
        assert!(d < tol, "{:?} vs {x:?}", p.translation.vector);
    };
    close(a.flange(&[0.0; 6]), [1.580, 0.0, 1.765], 1e-12);
    close(b.flange(&[0.0; 6]), [1.270, 0.0, 1.570], 1e-12);
    close(
        b.flange(&deg([0.0, 0.0, 0.0, 0.0, 90.0, 0.0])),
        [1.135, 0.0, 1.435],
        1e-12,
    );
    close(
        b.flange(&deg([0.0, 30.0, -30.0, 0.0, 0.0, 0.0])),
        [1.720, 0.0, 1.4494],
        1e-4,
    );
    // tool0 is the flange turned +90° about y: its z axis is the flange x.
    let t = a.tool0(&[0.0; 6]);
    assert!((t.rotation * Vector3::z() - Vector3::x()).norm() < 1e-9);
    assert_eq!(a.joints.len(), 6);
    assert_eq!(a.links.len(), 7);
    assert_eq!(a.joints[1].name, "joint_2");
}

#[test]
fn inverse_kinematics_round_trips_to_1e9_rad() {
    let arm = Chain::irb4600_40_255();
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    let mut rnd = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut n = 0;
    while n < 2000 {
        let q: [f64; 6] = core::array::from_fn(|j| {
            let (lo, hi) = (arm.joints[j].lower.max(-3.0), arm.joints[j].upper.min(3.0));
            lo + (hi - lo) * rnd()
        });
        // Stay clear of the wrist singularity (q5 = 0) and the elbow
        // stretch, where the solution is not unique to 1e-9.
        if q[4].abs() < 0.05 || (q[2] + 1.4339).abs() < 0.05 {
            continue;
        }
        let target = arm.flange(&q);
        let seed = q.map(|v| v + 0.05 * (rnd() - 0.5));
        let s = arm.inverse(&target, &seed).expect("reachable");
        let err = s
            .iter()
            .zip(&q)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-9, "q {q:?} -> {s:?} ({err:e})");
        n += 1;
    }
    // Out of reach: a clear None.
    let far = nalgebra::Isometry3::translation(5.0, 0.0, 1.0);
    assert!(arm.inverse(&far, &[0.0; 6]).is_none());
}

#[test]
fn the_circle_keeps_the_wrist_still_and_is_the_stated_circle() {
    let arm = Chain::irb4600_40_255();
    let c = Circle::default();
    let path = c.generate(&arm).unwrap();
    assert_eq!(path.q.len(), 12_951);
    let start = deg(arm_sim::circle::START_POSE_DEG);
    for (a, b) in path.q[0].iter().zip(&start) {
        assert!((a - b).abs() < 2e-3, "start pose {:?}", path.q[0]);
    }
    let mut worst = 0.0f64;
    for q in &path.q {
        assert!(q[3].abs() < 1e-9 && q[5].abs() < 1e-9, "{q:?}");
        let p = arm.flange(q).translation.vector;
        let r = ((p.x - c.centre.x).powi(2) + (p.y - c.centre.y).powi(2)).sqrt();
        worst = worst
            .max((r - c.radius).abs())
            .max((p.z - c.centre.z).abs());
    }
    assert!(worst < 1e-6, "tool path off the circle by {worst} m");
    // Ends where it started, at rest.
    let (a, b) = (path.q[0], *path.q.last().unwrap());
    assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9));
}

#[test]
fn the_papers_data_is_a_circle_of_radius_0_4217() {
    let tr = mdlg_core::read_csv_file(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/paper/PVT5.csv"
    ))
    .unwrap();
    let arm = Chain::irb4600_40_255();
    let c = Circle::default().centre;
    for i in 0..tr.len() {
        let q: [f64; 6] = core::array::from_fn(|j| tr.joint(j)[i]);
        let p = arm.flange(&q).translation.vector;
        let r = ((p.x - c.x).powi(2) + (p.y - c.y).powi(2)).sqrt();
        assert!((r - 0.4217).abs() < 2e-4, "sample {i}: r = {r}");
        assert!((p.z - c.z).abs() < 2e-4, "sample {i}: z = {}", p.z);
    }
}

#[test]
fn rapier_link_poses_agree_with_the_kinematics() {
    let chain = Chain::irb4600_40_255();
    let q0 = deg([10.0, -20.0, 40.0, 30.0, 50.0, -20.0]);
    let mut arm = Arm::new(&chain, &q0, RAPIER);
    let mut worst = 0.0f64;
    for k in 0..1000 {
        // Gravity compensation plus a swaying torque: the arm moves.
        let g = chain.gravity_torques(&arm.state().q, 0.0);
        let s = (k as f64 * 0.01).sin();
        let tau: [f64; 6] =
            core::array::from_fn(|j| g[j] + 50.0 * s * [1.0, 2.0, 1.5, 0.2, 0.2, 0.05][j]);
        let st = arm.step(&tau);
        if k % 50 == 0 {
            let fk = chain.link_poses(&st.q);
            for (a, b) in arm.link_poses().iter().zip(&fk) {
                worst = worst.max((a.translation.vector - b.translation.vector).norm());
            }
        }
    }
    let moved = arm
        .state()
        .q
        .iter()
        .zip(&q0)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(moved > 1e-3, "the arm should have moved ({moved})");
    assert!(worst < 1e-6, "Rapier vs kinematics: {worst} m");
}

#[test]
fn gravity_torques_hold_the_rapier_arm() {
    // τ = ∂V/∂q from the kinematics holds Rapier's arm still: the two
    // models agree on the statics.
    let chain = Chain::irb4600_40_255();
    let q0 = deg(arm_sim::circle::START_POSE_DEG);
    let mut arm = Arm::new(&chain, &q0, RAPIER);
    let tau = chain.gravity_torques(&q0, 0.0);
    for _ in 0..1000 {
        arm.step(&tau);
    }
    let drift = arm
        .state()
        .q
        .iter()
        .zip(&q0)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(drift < 1e-4, "drift {drift} rad in 1 s");
    // And without it, the arm falls.
    let mut arm = Arm::new(&chain, &q0, RAPIER);
    for _ in 0..200 {
        arm.step(&[0.0; 6]);
    }
    assert!((arm.state().q[1] - q0[1]).abs() > 1e-2);
    // Peak gravity torque on joint 2 over its range (arm stretched forward).
    let peak = (-90..=150)
        .map(|d| {
            chain.gravity_torques(&deg([0.0, d as f64, -90.0 + 8.0, 0.0, 0.0, 0.0]), 0.0)[1].abs()
        })
        .fold(0.0, f64::max);
    eprintln!("peak static gravity torque on joint 2: {peak:.0} N·m (g = {G})");
    assert!(peak > 1000.0 && peak < 3000.0);
}

#[test]
fn bad_urdf_is_a_typed_error() {
    use arm_sim::ModelError;
    assert!(matches!(
        Chain::from_urdf("<robot"),
        Err(ModelError::Urdf(_))
    ));
    let two = r#"<robot name="r"><link name="base_link"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link></robot>"#;
    assert!(matches!(
        Chain::from_urdf(two),
        Err(ModelError::NotSerial(_))
    ));
    let text = include_str!("../../../assets/irb4600/irb4600_40_255.urdf")
        .replace("<mass value=\"60.0\"/>", "<mass value=\"-1\"/>");
    let text = text.replace("<mass value=\"65.0\"/>", "<mass value=\"-1\"/>");
    assert!(matches!(
        Chain::from_urdf(&text),
        Err(ModelError::BadValue { .. })
    ));
}

/// One solver substep per 1 ms step against four and sixteen: the arm
/// swinging under gravity from the circle's start pose with its joints
/// free (no servo holds it), 0.5 s. The step is first order in its
/// substep, so one substep's difference from the converged motion is
/// about four times four substeps'; with the servo holding the arm on the
/// circle the report moves by a few hundredths of a µm (README).
#[test]
fn one_substep_swings_the_arm_as_the_converged_step_does() {
    use arm_sim::{Arm, ArmConfig};
    let chain = Chain::irb4600_40_255();
    let q0 = arm_sim::circle::START_POSE_DEG.map(f64::to_radians);
    let run = |substeps| {
        let engine = arm_sim::Engine::Rapier { substeps };
        let mut arm = Arm::new(&chain, &q0, ArmConfig { engine, ..RAPIER });
        let mut st = arm.state();
        for _ in 0..500 {
            st = arm.step(&[0.0; 6]);
        }
        st
    };
    let (a, b, c) = (run(1), run(4), run(16));
    let moved = (0..6).map(|j| (c.q[j] - q0[j]).abs()).fold(0.0, f64::max);
    let err = |x: &arm_sim::physics::ArmState| {
        (0..6).map(|j| (x.q[j] - c.q[j]).abs()).fold(0.0, f64::max)
    };
    let (e1, e4) = (err(&a), err(&b));
    std::println!("fell {moved:.3} rad; 1 substep {e1:.2e}, 4 substeps {e4:.2e} from 16");
    assert!(moved > 0.1, "the arm falls: {moved} rad");
    assert!(e1 < 2e-3 * moved, "1 substep: {e1} of {moved}");
    assert!(e4 < e1 && e1 < 8.0 * e4, "first order: {e1} vs {e4}");
}
