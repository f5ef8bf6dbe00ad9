//! The published method, checked on the reconstructed signal.

use mdlg_core::alphabet::{Atom, BasisFn};
use mdlg_core::paper::{encode, PaperParams};
use mdlg_core::segment::stretch;
use mdlg_core::Trajectory;
use proptest::prelude::*;

fn uniform(n: usize, dt: f64) -> Vec<f64> {
    (0..n).map(|k| k as f64 * dt).collect()
}

#[test]
fn signal_made_of_atoms_comes_back_to_1e_12() {
    let n = 400;
    let t = uniform(n, 0.01);
    let coef = [0.3, -1.2, 0.8, 0.25, -0.6, 0.05, 0.11, -0.07];
    let q: Vec<f64> = (0..n)
        .map(|k| {
            let tau = k as f64 / (n - 1) as f64;
            BasisFn::PAPER_INITIAL
                .iter()
                .zip(coef)
                .map(|(f, c)| c * f.eval(tau))
                .sum()
        })
        .collect();
    let traj = Trajectory::new(t.clone(), vec![q.clone()]).unwrap();
    // A threshold no |ü| reaches: one segment, the initial alphabet suffices.
    let p = PaperParams {
        eps_accel: 1e9,
        ..PaperParams::default()
    };
    let enc = encode(&traj, &p).unwrap();
    assert_eq!(enc.joints[0].segments.len(), 1);
    assert_eq!(enc.joints[0].cost().grown_atoms, 0, "no atom should grow");
    let r = enc.reconstruct(&t);
    let err = q
        .iter()
        .zip(&r[0])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(err < 1e-12, "max error {err:e}");
}

#[test]
fn a_signal_outside_the_span_grows_one_atom_and_is_rebuilt() {
    let n = 300;
    let t = uniform(n, 0.01);
    let q: Vec<f64> = t
        .iter()
        .map(|&t| (7.3 * t).sin() * (-(t - 1.5).powi(2)).exp())
        .collect();
    let traj = Trajectory::new(t.clone(), vec![q.clone()]).unwrap();
    let p = PaperParams {
        eps_accel: 1e9,
        eps_energy: 1e-12,
        ..PaperParams::default()
    };
    let enc = encode(&traj, &p).unwrap();
    assert_eq!(enc.joints[0].cost().grown_atoms, 1);
    let r = enc.reconstruct(&t);
    let err = q
        .iter()
        .zip(&r[0])
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    // The grown atom is the residual itself, sampled on the segment's own grid.
    assert!(err < 1e-9, "max error {err:e}");
}

fn trap(a: &[f64], dt: f64) -> f64 {
    0.5 * dt * a.windows(2).map(|w| w[0] * w[0] + w[1] * w[1]).sum::<f64>()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    /// Every segment's stretched signal minus its reconstruction (evaluated by
    /// the joint-side code on the stretched grid) has residual energy under ε.
    #[test]
    fn random_smooth_signals_meet_the_energy_criterion(
        amps in prop::collection::vec(-1.0f64..1.0, 4),
        freqs in prop::collection::vec(0.1f64..3.0, 4),
        eps_accel in 0.01f64..2.0,
        eps_energy in 1e-10f64..1e-6,
    ) {
        let n = 500;
        let dt = 0.005;
        let t = uniform(n, dt);
        let q: Vec<f64> = t.iter().map(|&t| {
            amps.iter().zip(&freqs).map(|(a, f)| a * (f * t).sin()).sum()
        }).collect();
        let traj = Trajectory::new(t.clone(), vec![q.clone()]).unwrap();
        let p = PaperParams { eps_accel, eps_energy, ..PaperParams::default() };
        let enc = encode(&traj, &p).unwrap();
        let pj = &enc.joints[0];
        let atoms: Vec<Atom<'_>> = pj.alphabet.iter().map(|a| a.as_atom()).collect();
        let len = pj.len;
        let mut covered = 0;
        for s in &pj.segments {
            let us = stretch(&t[s.start..=s.end], &q[s.start..=s.end], len);
            let resid: Vec<f64> = us.iter().enumerate().map(|(i, u)| {
                u - mdlg_core::alphabet::eval_merged(&atoms, &s.alpha, i as f64 / (len - 1) as f64)
            }).collect();
            let e = trap(&resid, traj.mean_dt());
            prop_assert!(e < eps_energy, "segment {}..{}: residual energy {e:e} >= {eps_energy:e}", s.start, s.end);
            covered += s.end - s.start;
        }
        prop_assert_eq!(covered, n - 1, "segments must tile the signal");
    }
}

#[test]
fn bad_thresholds_are_typed_errors() {
    let traj = Trajectory::new(vec![0.0, 1.0, 2.0], vec![vec![0.0, 1.0, 2.0]]).unwrap();
    for p in [
        PaperParams {
            eps_accel: f64::NAN,
            ..PaperParams::default()
        },
        PaperParams {
            eps_energy: -1.0,
            ..PaperParams::default()
        },
    ] {
        assert!(matches!(
            encode(&traj, &p),
            Err(mdlg_core::paper::PaperError::BadParameter { .. })
        ));
    }
}

/// Fewer samples than atoms (4 samples, 8 initial atoms): a typed error, not a panic.
#[test]
fn too_short_for_the_alphabet_is_an_error() {
    let t = vec![0.0, 1.0, 2.0, 3.0];
    let traj = mdlg_core::Trajectory::new(t, vec![vec![0.0, 1.0, 0.0, 1.0]]).unwrap();
    let r = mdlg_core::paper::encode(&traj, &mdlg_core::paper::PaperParams::default());
    assert!(
        matches!(r, Err(mdlg_core::paper::PaperError::SingularGram { .. })),
        "{r:?}"
    );
}
