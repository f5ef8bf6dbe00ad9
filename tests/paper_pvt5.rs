//! The published method on the paper's own data (`assets/paper/PVT5.csv`):
//! pins what `cargo run --release --example paper_pvt5` reports.

use mdlg_core::{paper, read_csv_file};

#[test]
fn paper_method_on_pvt5_keeps_its_reported_figures() {
    let traj = read_csv_file(mdlg::asset("paper/PVT5.csv")).unwrap();
    let enc = paper::encode(&traj, &paper::PaperParams::default()).unwrap();
    let moving = |j: usize| !traj.is_still(j, 1e-6);
    assert_eq!(
        (0..6).filter(|&j| moving(j)).collect::<Vec<_>>(),
        [0, 1, 2, 4]
    );
    let c = enc.cost_of(moving);
    assert_eq!(c.segments, 30);
    assert_eq!(c.coefficients, 252);
    assert_eq!(c.coefficients_and_beta, 282);
    assert_eq!((c.atoms, c.grown_atoms, c.grown_samples), (35, 3, 418));
    // The reconstruction, measured against the input samples.
    let r = enc.reconstruct(traj.times());
    for j in (0..6).filter(|&j| moving(j)) {
        let err = traj
            .joint(j)
            .iter()
            .zip(&r[j])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 3.0e-5, "joint {}: max error {err:e} rad", j + 1);
    }
}

#[test]
fn one_segment_per_joint_hides_the_trajectory_in_the_alphabet() {
    // With a coarse segmentation threshold each joint is one segment and its
    // residual atom is the whole signal: few coefficients, a large alphabet.
    let traj = read_csv_file(mdlg::asset("paper/PVT5.csv")).unwrap();
    let p = paper::PaperParams {
        eps_accel: 0.2,
        ..Default::default()
    };
    let enc = paper::encode(&traj, &p).unwrap();
    let c = enc.cost_of(|j| !traj.is_still(j, 1e-6));
    assert_eq!((c.segments, c.coefficients, c.grown_atoms), (4, 36, 4));
    assert_eq!(c.grown_samples, 4 * 519);
}
