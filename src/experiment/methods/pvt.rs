//! PVT records: per joint an 8-byte position-velocity-time record
//! ([`mdlg_baselines::pvt::PvtRecord`]), six per 48-byte frame (0x181), at knots
//! common to all joints chosen greedily so that Hermite interpolation with
//! the exact knot velocities meets `tol` at every 1 ms sample.

use mdlg_core::Trajectory;

use super::{at, knot_tail, push_ahead, pvt_frame, q_at, Plan, BASE_START_NS, DT_NS};
use crate::experiment::knots;
use crate::experiment::{Setup, DT};
use mdlg_baselines::pvt::{PVT_P_UNIT, PVT_V_UNIT};

/// Greedy PVT knots: from each knot, the farthest next knot (≤ 255 ms)
/// such that Hermite interpolation with the exact knot velocities meets
/// `tol` at every 1 ms sample of every joint.
fn pvt_knots(traj: &Trajectory, tol: f64) -> Vec<usize> {
    let n = traj.len();
    let vel = |j: usize, k: usize| -> f64 {
        let q = traj.joint(j);
        if k == 0 || k + 1 >= n {
            0.0
        } else {
            (q[k + 1] - q[k - 1]) / (2.0 * DT)
        }
    };
    let fits = |a: usize, b: usize| -> bool {
        for j in 0..traj.joints() {
            let q = traj.joint(j);
            let h = (b - a) as f64 * DT;
            // What the drive will get: positions and velocities quantised.
            let qp = |x: f64| (x / PVT_P_UNIT).round() * PVT_P_UNIT;
            let qv = |x: f64| (x / PVT_V_UNIT).round() * PVT_V_UNIT;
            let (v0, v1) = (qv(vel(j, a)) * h, qv(vel(j, b)) * h);
            let (pa, pb) = (qp(q[a]), qp(q[b]));
            for k in a + 1..b {
                let s = (k - a) as f64 / (b - a) as f64;
                let (p, _, _) = knots::hermite(pa, v0, pb, v1, s);
                if (p - q[k]).abs() > tol {
                    return false;
                }
            }
        }
        true
    };
    let mut out = vec![0];
    let mut a = 0;
    while a + 1 < n {
        let mut best = a + 1;
        let mut b = a + 1;
        while b < n && b - a <= 255 {
            if fits(a, b) {
                best = b;
            } else if b - a > 8 {
                break;
            }
            b += 1;
        }
        out.push(best);
        a = best;
    }
    out
}

/// Plans the PVT frames and the joints.
pub(crate) fn plan(setup: &Setup) -> anyhow::Result<Plan> {
    let traj = &setup.traj;
    let n = traj.len();
    let phy = setup.phy;
    let mut frames = Vec::new();
    let mut sides = Vec::new();
    let (numbers, start_ns) = {
        let ks = pvt_knots(traj, setup.tol);
        let start = BASE_START_NS;
        let vel = |j: usize, k: usize| -> f64 {
            if j >= traj.joints() || k == 0 || k + 1 >= n {
                0.0
            } else {
                (traj.joint(j)[k + 1] - traj.joint(j)[k - 1]) / (2.0 * DT)
            }
        };
        let mut slot = 0u64;
        for (i, &k) in ks.iter().enumerate() {
            let dur = ks.get(i + 1).map_or(0, |&b| (b - k) as u8);
            let v: [f64; 6] = core::array::from_fn(|j| vel(j, k));
            let f = pvt_frame(&q_at(traj, k), &v, dur);
            // Knot i is needed when playback enters the interval before it.
            let prev = if i == 0 { 0 } else { ks[i - 1] };
            let needed = at(start, prev as f64 * DT);
            push_ahead(&mut frames, &mut slot, phy, f, needed, 20 * DT_NS);
        }
        knot_tail(&mut frames, &mut sides, true, 0.0, start);
        (3 * 6 * ks.len() as u64, start)
    };
    Ok(Plan::sorted(frames, numbers, start_ns, sides))
}
