//! The arm holds its home pose under gravity with the joint drives' motor
//! models and gravity feed-forward from the kinematics: the loop the
//! `circle` binary closes, without the bus.

use arm_sim::{Arm, ArmConfig, Chain};
use joint_sim::motor::{Axis, DriveParams, IRB4600_LOAD_INERTIA};
use mdlg_core::poly::State;

/// Runs `secs` of the home pose with drives, returns the largest joint
/// deviation \[rad\] after the first 0.1 s.
fn hold(chain: &Chain, home: [f64; 6], secs: f64, payload_ff: bool) -> f64 {
    let params: [DriveParams; 6] =
        core::array::from_fn(|j| DriveParams::irb4600(j, IRB4600_LOAD_INERTIA[j]));
    let mut axes: [Axis; 6] =
        core::array::from_fn(|j| Axis::new(params[j], IRB4600_LOAD_INERTIA[j]));
    let cfg = ArmConfig {
        armature: core::array::from_fn(|j| params[j].reflected_inertia()),
        ..ArmConfig::default()
    };
    let mut arm = Arm::new(chain, &home, cfg);
    let mut worst = 0.0f64;
    let n = (secs / cfg.dt).round() as usize;
    for k in 0..n {
        let st = arm.state();
        let g = if payload_ff {
            chain.gravity_torques(&st.q, 0.0)
        } else {
            [0.0; 6]
        };
        let tau: [f64; 6] = core::array::from_fn(|j| {
            let r = State {
                p: home[j],
                v: 0.0,
                a: 0.0,
            };
            let o = axes[j].control(r, st.q[j], g[j], cfg.dt);
            o.torque + axes[j].friction(st.v[j])
        });
        let st = arm.step(&tau);
        if k >= 100 {
            for j in 0..6 {
                worst = worst.max((st.q[j] - home[j]).abs());
            }
        }
    }
    worst
}

#[test]
fn holds_home_for_two_seconds_with_gravity_feed_forward() {
    let chain = Chain::irb4600_40_255();
    let home = arm_sim::circle::START_POSE_DEG.map(f64::to_radians);
    let with_ff = hold(&chain, home, 2.0, true);
    let without = hold(&chain, home, 2.0, false);
    eprintln!("home pose, 2 s: max joint deviation {with_ff:.2e} rad with gravity feed-forward, {without:.2e} rad without");
    // Stated bound: 1e-5 rad (0.0006°) with feed-forward (measured 6.9e-7).
    assert!(with_ff < 1e-5, "{with_ff}");
    assert!(without > with_ff, "feed-forward must help");
}
