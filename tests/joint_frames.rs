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
}
