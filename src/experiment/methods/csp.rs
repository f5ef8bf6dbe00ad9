//! Set-point streaming: six INT32 targets (10 nrad units) in one 24-byte
//! broadcast (0x180) per cycle, three cycles ahead; the drive interpolates
//! with Catmull–Rom velocities. `csp-1khz` every 1 ms cycle (cyclic
//! synchronous position), `stream-25ms` every 25 ms (what the paper's
//! simulation fed its joints).

use super::{at, frame_ns, knot_tail, q_at, setpoint_frame, Plan, Planned, BASE_START_NS};
use crate::experiment::{Method, Setup, DT};

/// Plans the set-point frames of `method` (`Csp1k` or `Stream25`) and its joints.
pub(crate) fn plan(setup: &Setup, method: Method) -> anyhow::Result<Plan> {
    let traj = &setup.traj;
    let n = traj.len();
    let phy = setup.phy;
    let mut frames = Vec::new();
    let mut sides = Vec::new();
    let (numbers, start_ns) = {
        let step = if method == Method::Csp1k { 1 } else { 25 };
        let period = step as f64 * DT;
        let start = BASE_START_NS;
        let mut k = 0usize;
        let mut i = 0u64;
        while k < n {
            let f = setpoint_frame(&q_at(traj, k));
            let t_k = k as f64 * DT;
            // Needed when playback reaches knot k − 2 (Catmull–Rom).
            let needed = at(start, (t_k - 2.0 * period).max(0.0));
            let send = at(start, t_k - 3.0 * period).min(needed);
            let send = if t_k < 3.0 * period {
                i * frame_ns(phy, &f)
            } else {
                send
            };
            frames.push(Planned {
                at_ns: send,
                frame: f,
                deadline_ns: Some(needed),
                setup: false,
            });
            i += 1;
            if k + 1 == n {
                break;
            }
            k = (k + step).min(n - 1);
        }
        knot_tail(&mut frames, &mut sides, false, period, start);
        (6 * i, start)
    };
    Ok(Plan::sorted(frames, numbers, start_ns, sides))
}
