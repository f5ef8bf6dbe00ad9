//! The articulated-body engine ([`arm_sim::Dynamics`], [`Engine::Articulated`])
//! against physics it must obey and against Rapier's multibody.

use arm_sim::kinematics::G;
use arm_sim::{Arm, ArmConfig, Chain, Dynamics, Engine};

fn start() -> [f64; 6] {
    arm_sim::circle::START_POSE_DEG.map(f64::to_radians)
}

/// Joint angles spread over the IRB 4600's range (xorshift, fixed seed).
fn poses(n: usize) -> Vec<[f64; 6]> {
    let chain = Chain::irb4600_40_255();
    let mut x = 0x9E37_79B9_7F4A_7C15u64;
    let mut rnd = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| {
            core::array::from_fn(|j| {
                let (lo, hi) = (
                    chain.joints[j].lower.max(-3.0),
                    chain.joints[j].upper.min(3.0),
                );
                lo + (hi - lo) * rnd()
            })
        })
        .collect()
}

fn max_diff(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// The torques of the kinematics' statics (`∂V/∂q`) leave a resting arm
/// with no acceleration, anywhere in its range.
#[test]
fn gravity_torques_give_no_acceleration() {
    let chain = Chain::irb4600_40_255();
    let d = Dynamics::new(&chain, G, [0.0; 6]);
    for q in poses(200) {
        let g = chain.gravity_torques(&q, 0.0);
        let a = d.acceleration(&q, &[0.0; 6], &g);
        assert!(a.iter().all(|x| x.abs() < 1e-9), "{q:?}: {a:?}");
        // Without them it falls (joint 2 or 3 carry most of the arm).
        let free = d.acceleration(&q, &[0.0; 6], &[0.0; 6]);
        assert!(free.iter().any(|x| x.abs() > 0.1), "{q:?}: {free:?}");
    }
}

/// The response to a unit torque on each joint is the inverse mass
/// matrix's column: it must come out symmetric and positive definite (a
/// wrong transform or cross product breaks the symmetry), and the
/// armature must add to the mass matrix's diagonal: `(M + A)⁻¹ = M⁻¹ −
/// M⁻¹ A (M + A)⁻¹`, checked column by column.
#[test]
fn the_inverse_mass_matrix_is_symmetric_positive_and_takes_the_armature() {
    let chain = Chain::irb4600_40_255();
    let arm = [0.8, 1.3, 0.6, 0.05, 0.04, 0.01];
    let plain = Dynamics::new(&chain, G, [0.0; 6]);
    let rotor = Dynamics::new(&chain, G, arm);
    let column = |d: &Dynamics, q: &[f64; 6], qd: &[f64; 6], j: usize| -> [f64; 6] {
        let base = d.acceleration(q, qd, &[0.0; 6]);
        let mut tau = [0.0; 6];
        tau[j] = 1.0;
        let a = d.acceleration(q, qd, &tau);
        core::array::from_fn(|i| a[i] - base[i])
    };
    for (n, q) in poses(50).iter().enumerate() {
        // Velocities must not change M⁻¹ (they only bias the force).
        let qd = [0.3, -0.5, 0.7, 1.1, -0.9, 2.0].map(|v| v * (n % 3) as f64);
        let m: Vec<[f64; 6]> = (0..6).map(|j| column(&plain, q, &qd, j)).collect();
        let ma: Vec<[f64; 6]> = (0..6).map(|j| column(&rotor, q, &qd, j)).collect();
        let scale = (0..6).map(|j| m[j][j]).fold(0.0, f64::max);
        for i in 0..6 {
            assert!(m[i][i] > 0.0, "{q:?}: diagonal {i} {}", m[i][i]);
            for j in 0..6 {
                let asym = (m[i][j] - m[j][i]).abs();
                assert!(
                    asym < 1e-9 * scale,
                    "{q:?}: M⁻¹[{i}][{j}] {} vs {}",
                    m[i][j],
                    m[j][i]
                );
                // (M + A)⁻¹ e_j = M⁻¹ e_j − M⁻¹ A (M + A)⁻¹ e_j.
                let rhs = m[j][i] - (0..6).map(|k| m[k][i] * arm[k] * ma[j][k]).sum::<f64>();
                assert!(
                    (ma[j][i] - rhs).abs() < 1e-9 * scale,
                    "{q:?}: armature column {j} row {i}: {} vs {rhs}",
                    ma[j][i]
                );
            }
        }
        // Positive definite: Cholesky of the symmetric part succeeds.
        let mm = nalgebra::Matrix6::from_fn(|i, j| 0.5 * (m[j][i] + m[i][j]));
        assert!(mm.cholesky().is_some(), "{q:?}: M⁻¹ not positive definite");
    }
}

/// With no torque and no friction the arm's energy is conserved: the
/// articulated-body engine's Runge–Kutta step keeps it to about 10⁻⁸ of
/// the energy exchanged over a 1 s swing from the circle's start pose
/// (with and without rotor inertias).
#[test]
fn a_free_swing_conserves_energy() {
    let chain = Chain::irb4600_40_255();
    for armature in [[0.0; 6], [0.8, 1.3, 0.6, 0.05, 0.04, 0.01]] {
        let d = Dynamics::new(&chain, G, armature);
        let q0 = start();
        let mut arm = Arm::new(
            &chain,
            &q0,
            ArmConfig {
                armature,
                ..ArmConfig::default()
            },
        );
        let e0 = d.energy(&q0, &[0.0; 6]);
        let (mut drift, mut swing) = (0.0f64, 0.0f64);
        for _ in 0..1000 {
            let s = arm.step(&[0.0; 6]);
            drift = drift.max((d.energy(&s.q, &s.v) - e0).abs());
            swing = swing
                .max(d.energy(&s.q, &[0.0; 6]) - e0)
                .max(e0 - d.energy(&s.q, &[0.0; 6]));
        }
        println!("armature {armature:?}: exchanged {swing:.3} J, drift {drift:.3e} J");
        assert!(swing > 100.0, "the arm swings: {swing} J");
        assert!(drift < 1e-8 * swing, "energy drift {drift} J of {swing} J");
    }
}

/// The same free fall (0.5 s from the circle's start pose, no torque) in
/// the articulated-body engine and in Rapier's multibody at 1, 4, 16 and
/// 64 solver substeps: Rapier converges onto the articulated-body motion,
/// its difference falling as 1/substeps (first order), so what is left
/// at any substep count is Rapier's step error, not a different model.
#[test]
fn rapier_converges_onto_the_articulated_body_motion() {
    let chain = Chain::irb4600_40_255();
    let q0 = start();
    let run = |engine| {
        let mut arm = Arm::new(
            &chain,
            &q0,
            ArmConfig {
                engine,
                ..ArmConfig::default()
            },
        );
        let mut st = arm.state();
        for _ in 0..500 {
            st = arm.step(&[0.0; 6]);
        }
        st
    };
    let aba = run(Engine::Articulated);
    let moved = max_diff(&aba.q, &q0);
    let errs: Vec<f64> = [1, 4, 16, 64]
        .iter()
        .map(|&substeps| max_diff(&run(Engine::Rapier { substeps }).q, &aba.q))
        .collect();
    println!("fell {moved:.3} rad; Rapier at 1/4/16/64 substeps off by {errs:?}");
    assert!(moved > 0.1, "the arm falls: {moved} rad");
    for w in errs.windows(2) {
        let r = w[1] / w[0];
        assert!((0.2..0.3).contains(&r), "first order onto it: {errs:?}");
    }
    assert!(errs[3] < 1e-4 * moved, "{errs:?} of {moved}");
}
