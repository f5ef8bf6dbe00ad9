//! ROS 2 bags end to end: the committed fixture (`assets/bags/ruckig_arm.mcap`,
//! written by `assets/bags/make_fixture.py` with `mcap-ros2-support` from
//! Ruckig moves) → `mdlg encode` → `mdlg decode --mcap` → the rebuilt
//! JointState bag, within tol of the recorded positions at every stamp.

use std::path::{Path, PathBuf};
use std::process::Command;

use mdlg::bag::{read, ReadOptions};

fn mdlg(args: &[&str]) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_mdlg"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "mdlg {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn fixture() -> PathBuf {
    mdlg::asset("bags/ruckig_arm.mcap")
}

fn opts(topic: &str) -> ReadOptions {
    ReadOptions {
        topic: Some(topic.into()),
        ..ReadOptions::default()
    }
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mdlg-bag-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Encodes `topic` of the fixture, decodes it at the fixture's stamps into a
/// bag, and returns the largest difference from the recorded positions.
fn round_trip(topic: &str, tol: &str, name: &str) -> f64 {
    let d = dir(name);
    let (log, out) = (d.join("frames.log"), d.join("rebuilt.mcap"));
    let bag = fixture();
    mdlg(&[
        "encode",
        s(&bag),
        "--topic",
        topic,
        "--tol",
        tol,
        "-o",
        s(&log),
    ]);
    mdlg(&[
        "decode",
        s(&log),
        "--at",
        s(&bag),
        "--topic",
        topic,
        "--mcap",
        s(&out),
    ]);
    let recorded = read(&std::fs::read(&bag).unwrap(), &opts(topic)).unwrap();
    let rebuilt = read(&std::fs::read(&out).unwrap(), &opts("/joint_states")).unwrap();
    assert_eq!(rebuilt.names, recorded.names, "joint names carried over");
    assert_eq!(rebuilt.t0_ns, recorded.t0_ns, "start stamp carried over");
    let (a, b) = (&recorded.traj, &rebuilt.traj);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.times().iter().zip(b.times()) {
        assert!((x - y).abs() <= 1e-9, "stamps {x} vs {y}");
    }
    (0..a.joints())
        .flat_map(|j| {
            a.joint(j)
                .iter()
                .zip(b.joint(j))
                .map(|(x, y)| (x - y).abs())
        })
        .fold(0.0, f64::max)
}

#[test]
fn joint_states_bag_round_trip_within_tol() {
    let err = round_trip("/joint_states", "1e-5", "js");
    assert!(err <= 1e-5, "max error {err}");
    assert!(err > 1e-7, "a real encoding, not a copy: {err}");
}

#[test]
fn joint_trajectory_bag_round_trip_within_tol() {
    let err = round_trip("/arm_controller/joint_trajectory", "1e-4", "jt");
    assert!(err <= 1e-4, "max error {err}");
}

#[test]
fn fixture_reads_by_the_rules() {
    let bytes = std::fs::read(fixture()).unwrap();
    let js = read(&bytes, &opts("/joint_states")).unwrap();
    assert_eq!(js.names.len(), 6);
    assert_eq!(js.traj.len(), 844);
    // The gripper's messages on the same topic are skipped and counted.
    assert_eq!(js.skipped, 34);
    // Epoch stamps, times relative to the first in integer nanoseconds.
    assert_eq!(js.t0_ns, 1_765_000_000_000_000_000);
    assert!((js.traj.times()[1] - 0.004).abs() < 2e-4);
    // Reordered messages are read by name: joint 1's column is continuous
    // across message 20 (names reversed there).
    let q = js.traj.joint(0);
    let jump = q
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .fold(0.0, f64::max);
    assert!(jump < 0.01, "largest step of joint 1: {jump}");
    // --joints picks and orders.
    let pick = ReadOptions {
        joints: Some(vec!["joint_3".into(), "joint_1".into()]),
        ..opts("/joint_states")
    };
    let two = read(&bytes, &pick).unwrap();
    assert_eq!(two.traj.joint(0), js.traj.joint(2));
    assert_eq!(two.traj.joint(1), js.traj.joint(0));
    // Resampling: a uniform grid at the median period.
    let rs = read(
        &bytes,
        &ReadOptions {
            resample: true,
            ..opts("/joint_states")
        },
    )
    .unwrap();
    let t = rs.traj.times();
    let h = t[1] - t[0];
    assert!((h - 0.004).abs() < 2e-4);
    assert!(t.windows(2).all(|w| ((w[1] - w[0]) - h).abs() < 1e-9));
    // The trajectory topic: 10 ms points from time_from_start.
    let jt = read(&bytes, &opts("/arm_controller/joint_trajectory")).unwrap();
    assert_eq!(jt.t0_ns, 0);
    assert!((jt.traj.times()[1] - 0.01).abs() < 1e-12);
}

#[test]
fn no_topic_given_with_two_joint_topics_is_an_error_naming_them() {
    let bytes = std::fs::read(fixture()).unwrap();
    let e = read(&bytes, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("--topic") && e.contains("/joint_states"), "{e}");
    let e = read(&bytes, &opts("/nope")).unwrap_err().to_string();
    assert!(e.contains("no topic /nope"), "{e}");
    let e = read(
        &bytes,
        &ReadOptions {
            joints: Some(vec!["joint_1".into(), "joint_9".into()]),
            ..opts("/joint_states")
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("joint_9"), "{e}");
}

#[test]
fn mutated_bags_give_errors_never_panics() {
    let bytes = std::fs::read(fixture()).unwrap();
    let mut x = 0x9E37_79B9_7F4A_7C15u64;
    let mut rnd = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let mut refused = 0;
    for case in 0..300 {
        let mut b = bytes.clone();
        match case % 3 {
            0 => b.truncate(rnd() as usize % bytes.len()),
            1 => {
                for _ in 0..1 + rnd() % 8 {
                    let i = rnd() as usize % b.len();
                    b[i] ^= 1 << (rnd() % 8);
                }
            }
            _ => {
                let i = rnd() as usize % (b.len() - 8);
                b[i..i + 4].copy_from_slice(&u32::MAX.to_le_bytes());
            }
        }
        if read(&b, &opts("/joint_states")).is_err() {
            refused += 1;
        }
    }
    assert!(refused > 100, "most mutations are refused: {refused}");
}
