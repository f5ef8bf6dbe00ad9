//! `assets/frames/pvt5.log` (played by the firmware and the joint-sim
//! checksum example) is what `cargo run --example joint_frames` makes today:
//! an encoder change that alters the frames must regenerate it.

#[test]
fn recorded_frames_are_current() {
    let tr = mdlg_core::read_csv_file(mdlg::asset("paper/PVT5.csv")).unwrap();
    let enc = mdlg_core::encoder::encode(&tr, &mdlg::recording::PVT5_PARAMS).unwrap();
    let log = mdlg::recording::log(&enc, &Default::default()).unwrap();
    let committed = std::fs::read_to_string(mdlg::asset("frames/pvt5.log")).unwrap();
    assert!(
        log == committed,
        "assets/frames/pvt5.log is stale: run `cargo run --release --example joint_frames` \
         and update firmware/joint-fw/expected.txt"
    );
    let secured = mdlg::recording::log_secured(&enc, &Default::default()).unwrap();
    let committed = std::fs::read_to_string(mdlg::asset("frames/pvt5-secured.log")).unwrap();
    assert!(
        secured == committed,
        "assets/frames/pvt5-secured.log is stale: run `cargo run --release --example joint_frames`"
    );
    // The secured recording plays exactly as the plain one.
    let plain = joint_sim::checksum::play_log::<6>(&log, 1000, 60_000);
    let sec = joint_sim::checksum::play_log_with::<6>(
        &secured,
        1000,
        60_000,
        Some(joint_sim::checksum::RECORDING_KEY),
    );
    assert_eq!(sec, plain);
    assert_eq!(sec.rejected, 0);
    // Joints without the key, or with another, take none of it.
    let other = joint_sim::checksum::play_log_with::<6>(
        &secured,
        1000,
        2_000,
        Some(mdlg_secure::Key(*b"another arm key!")),
    );
    assert!(other.rejected > 0);
    assert_ne!(other.checksum, plain.checksum);
}
