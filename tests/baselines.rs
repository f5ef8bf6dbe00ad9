//! MDLg against the baselines a user compares with, on generated
//! planner-like trajectories: every method meets tol on its decoded frames,
//! and MDLg needs at most half the wire bits of the best of them at 1e-4
//! and 1e-5 rad.

use mdlg::gen::{generate, GenParams, Kind};
use mdlg_baselines::compare;

#[test]
fn mdlg_needs_at_most_half_the_bits_of_the_best_baseline() {
    for (kind, tol) in Kind::ALL.into_iter().flat_map(|k| [(k, 1e-4), (k, 1e-5)]) {
        let traj = generate(
            kind,
            &GenParams {
                seed: 7,
                duration: 2.5,
                ..GenParams::default()
            },
        );
        let figs = compare(&traj, tol).unwrap();
        assert_eq!(figs.len(), 7);
        assert_eq!(
            (figs[0].method.as_str(), figs[1].method.as_str()),
            ("mdlg", "mdlg-fast")
        );
        for f in &figs {
            assert!(f.error.is_none(), "{}: {:?}", f.method, f.error);
            assert!(
                f.max_err_rad <= tol,
                "{} on {}: {}",
                f.method,
                kind.name(),
                f.max_err_rad
            );
            assert!(f.wire_bits > 0 && f.frames > 0);
        }
        let mdlg = figs[0].wire_bits;
        let best = figs[2..].iter().map(|f| f.wire_bits).min().unwrap();
        assert!(
            2 * mdlg <= best,
            "{} at {tol}: mdlg {mdlg} bits, best baseline {best}",
            kind.name()
        );
    }
}

/// The planner classes issue 17 names (`assets/weak/`, from Ruckig, TOPP-RA
/// and sums of sinusoids; `tools/weak_classes.py`), class by class: MDLg's
/// wire bits against the best baseline's, at most half at 1e-4 and 1e-5
/// rad for every class (Ruckig's S-curves at 1e-5 stood at 0.58–0.61
/// before jerk profiles).
#[test]
fn each_weak_class_against_the_best_baseline() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/weak");
    let mut worst = std::collections::BTreeMap::<(String, String), f64>::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|x| x != "csv") {
            continue;
        }
        let name = path.file_stem().unwrap().to_str().unwrap().to_string();
        let class = name.rsplit_once('_').unwrap().0.to_string();
        let traj = mdlg_core::read_csv_file(&path).unwrap();
        for tol in [1e-4, 1e-5] {
            let figs = compare(&traj, tol).unwrap();
            assert_eq!(figs[0].method, "mdlg");
            assert!(figs[0].max_err_rad <= tol, "{name} at {tol}");
            let best = figs[2..].iter().map(|f| f.wire_bits).min().unwrap();
            let ratio = figs[0].wire_bits as f64 / best as f64;
            let w = worst
                .entry((class.clone(), format!("{tol:e}")))
                .or_insert(0.0);
            *w = w.max(ratio);
        }
    }
    assert_eq!(worst.len(), 8, "four classes at two tolerances: {worst:?}");
    for ((class, tol), ratio) in &worst {
        let limit = 0.5;
        assert!(
            *ratio <= limit,
            "{class} at {tol}: {ratio:.3} of the best baseline's wire bits (limit {limit})"
        );
    }
}
