//! Joints that move as a constant plus a ±1 sum of earlier joints (a
//! parallelogram linkage, a coupled wrist): found once from the whole
//! trajectory and declared in the stream's configuration, so that such a
//! joint's blocks can be residuals on its predictors' segments.

use crate::stream::{Predictors, MAX_JOINTS};
use crate::trajectory::Trajectory;
use alloc::vec::Vec;

/// Joints whose samples are, to within a few tol over the whole
/// trajectory, a constant plus a ±1 sum of up to three earlier joints'
/// (each predictor moving): the predictors the stream declares. The
/// encoder still codes a block unpredicted wherever that is shorter.
pub(super) fn detect_predictors(traj: &Trajectory, tol: f64) -> Predictors {
    let mut p = Predictors::default();
    let n = traj.joints().min(MAX_JOINTS);
    let range = |v: &mut dyn Iterator<Item = f64>| {
        let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
        hi - lo
    };
    let moving: Vec<bool> = (0..n)
        .map(|j| range(&mut traj.joint(j).iter().copied()) > PRED_MIN_RANGE * tol)
        .collect();
    for j in 1..n {
        if !moving[j] {
            continue;
        }
        let cands: Vec<usize> = (0..j).filter(|&m| moving[m]).collect();
        let mut best: Option<(f64, u8, u8)> = None;
        // Every assignment of −1, 0, +1 to the candidates with 1 ..= 3 nonzero.
        let combos = 3usize.pow(cands.len().min(7) as u32);
        for code in 1..combos {
            let (mut plus, mut minus, mut c, mut nz) = (0u8, 0u8, code, 0);
            for &m in &cands {
                match c % 3 {
                    1 => (plus, nz) = (plus | 1 << m, nz + 1),
                    2 => (minus, nz) = (minus | 1 << m, nz + 1),
                    _ => {}
                }
                c /= 3;
            }
            if nz > 3 {
                continue;
            }
            let w = |m: usize| {
                if plus & 1 << m != 0 {
                    1.0
                } else if minus & 1 << m != 0 {
                    -1.0
                } else {
                    0.0
                }
            };
            // The residual's range, sample by sample, given up as soon as
            // it is over the limit or no less than the best so far (a
            // range only grows, so the pick is the one a full scan makes;
            // most combinations fail within a few samples).
            let limit = PRED_MAX_RESIDUAL * tol;
            let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
            let mut passed = true;
            for k in 0..traj.len() {
                let x =
                    traj.joint(j)[k] - cands.iter().map(|&m| w(m) * traj.joint(m)[k]).sum::<f64>();
                (lo, hi) = (lo.min(x), hi.max(x));
                if hi - lo > limit || best.is_some_and(|b| hi - lo >= b.0) {
                    passed = false;
                    break;
                }
            }
            let r = hi - lo;
            if passed && r <= limit && best.is_none_or(|b| r < b.0) {
                best = Some((r, plus, minus));
            }
        }
        if let Some((_, plus, minus)) = best {
            p.plus[j] = plus;
            p.minus[j] = minus;
        }
    }
    p
}

/// A predicted joint moves over more than this many tol.
const PRED_MIN_RANGE: f64 = 100.0;

/// Largest range of a prediction's residual over the trajectory \[tol\].
const PRED_MAX_RESIDUAL: f64 = 4.0;

#[cfg(test)]
mod tests {
    use super::super::test_util::{move_, sampled};
    use super::*;

    #[test]
    fn a_joint_that_is_a_sum_of_earlier_ones_is_declared_predicted() {
        // Joint 2 = joint 0 − joint 1 + 0.3 (a parallelogram linkage);
        // joint 3 moves on its own.
        let traj = sampled(500, 4, |j, t| {
            let a = move_(t, 0.4, 0.7);
            let b = move_(t - 0.05, 0.4, -0.4);
            match j {
                0 => a,
                1 => b,
                2 => a - b + 0.3,
                _ => crate::math::sin(7.0 * t) * 0.2,
            }
        });
        let p = detect_predictors(&traj, 1e-5);
        assert_eq!((p.plus[2], p.minus[2]), (0b01, 0b10));
        assert_eq!(p.of(3), 0);
        assert_eq!(p.of(1), 0, "independent joints are not predicted");
    }

    #[test]
    fn a_joint_that_stands_is_not_predicted() {
        let traj = sampled(300, 2, |j, t| if j == 0 { move_(t, 0.3, 0.5) } else { 0.1 });
        assert!(!detect_predictors(&traj, 1e-4).any());
    }
}
