//! The master predicts where a halt ends from its `PathStop`; the joints
//! brake by `joint_sim::Stop`. Both must agree on the stop's duration and
//! the stream time it travels, for the default and other profiles.

use joint_sim::{Stop, StopLimits};
use mdlg_core::poly::State;
use mdlg_master::PathStop;

#[test]
fn path_stop_matches_the_joints_profile() {
    for (accel, jerk) in [(5.0, 100.0), (2.0, 10.0), (20.0, 100.0), (1.0, 1000.0)] {
        let ps = PathStop { accel, jerk };
        let s = Stop::new(
            State {
                p: 0.0,
                v: 1.0,
                a: 0.0,
            },
            StopLimits { accel, jerk },
        );
        let d = s.duration();
        assert!(
            (ps.duration_s() - d).abs() < 1e-9,
            "{accel}/{jerk}: {} vs {d}",
            ps.duration_s()
        );
        let travel = s.state_at(d).p;
        assert!(
            (ps.distance_s() - travel).abs() < 1e-9,
            "{accel}/{jerk}: {} vs {travel}",
            ps.distance_s()
        );
    }
    let def = PathStop::default();
    assert!((def.duration_s() - 0.25).abs() < 1e-12);
    assert!((def.distance_s() - 0.125).abs() < 1e-12);
}
