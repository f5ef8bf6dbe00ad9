//! Fault scenarios through the whole system (MDLg): what is kept when the
//! bus loses frames, a joint's sensor fails, or the master falls silent.

use arm_sim::{Chain, Circle};
use mdlg::experiment::{self, FaultSpec, Method, MethodReport, Setup};

fn run(faults: &str) -> MethodReport {
    let circle = Circle {
        radius: 0.3,
        duration: 5.0,
        ..Circle::default()
    };
    let setup = Setup {
        faults: faults.parse::<FaultSpec>().unwrap(),
        ..Setup::circle("40-255", Chain::irb4600_40_255(), circle, 1e-6, 3).unwrap()
    };
    experiment::run(&setup, Method::Mdlg).unwrap().report
}

#[test]
fn ten_percent_loss_and_drift_lose_no_segment_and_nothing_jumps() {
    let r = run("loss=0.1,drift=200ppm");
    assert_eq!(r.segments_lost, 0, "{r:?}");
    assert_eq!(r.stops, 0, "{r:?}");
    assert!(r.ref_err_max_rad <= 1e-6 * 1.5, "{r:?}");
    assert!(r.max_ref_step_rad <= 1e-6, "{r:?}");
    assert!(r.tcp_err_max_mm < 0.1, "{r:?}");
}

#[test]
fn a_failed_sensor_stops_every_joint_within_10_ms_without_a_jump() {
    let r = run("ferr=j2@2s");
    assert_eq!(r.stops, 6, "{r:?}");
    let t = r.stop_time_s.unwrap();
    assert!((2.0..2.01).contains(&t), "{r:?}");
    assert!(r.stop_spread_ms <= 10.0, "{r:?}");
    assert!(r.max_ref_step_rad <= 1e-6, "{r:?}");
}

#[test]
fn a_silent_master_ends_in_one_stop_of_all_joints_together() {
    let r = run("master-silent@2s");
    assert_eq!(r.stops, 6, "{r:?}");
    assert!(r.stop_spread_ms <= 1.0, "{r:?}");
    assert!(r.stop_time_s.unwrap() >= 2.0, "{r:?}");
    assert!(r.max_ref_step_rad <= 1e-6, "{r:?}");
}

#[test]
fn bit_errors_spikes_and_a_bus_off_joint_lose_nothing() {
    let r = run("biterr=1e-4,spike=5ms@2%,busoff=j3@2s");
    assert_eq!(r.segments_lost, 0, "{r:?}");
    assert_eq!(r.stops, 0, "{r:?}");
    assert!(r.ref_err_max_rad <= 1e-6 * 1.5, "{r:?}");
    assert!(r.max_ref_step_rad <= 1e-6, "{r:?}");
}
