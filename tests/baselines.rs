//! MDLg against the baselines a user compares with, on generated
//! planner-like trajectories: every method meets tol on its decoded frames,
//! and MDLg needs at most half the wire bits of the best of them at 1e-4 rad.

use mdlg::baselines::compare;
use mdlg::gen::{generate, GenParams, Kind};

#[test]
fn mdlg_needs_at_most_half_the_bits_of_the_best_baseline_at_1e_4() {
    let tol = 1e-4;
    for kind in Kind::ALL {
        let traj = generate(
            kind,
            &GenParams {
                seed: 7,
                duration: 2.5,
                ..GenParams::default()
            },
        );
        let figs = compare(&traj, tol).unwrap();
        assert_eq!(figs.len(), 6);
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
        let best = figs[1..].iter().map(|f| f.wire_bits).min().unwrap();
        assert!(
            2 * mdlg <= best,
            "{}: mdlg {mdlg} bits, best baseline {best}",
            kind.name()
        );
    }
}
