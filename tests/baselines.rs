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
