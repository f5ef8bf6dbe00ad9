//! The paper's method as published (`mdlg_core::paper`): its grown atoms
//! travel first as one setup transfer (0x080, f32 samples), its β and α in
//! real-time frames ahead of need (`baselines::paper_realtime_frames`:
//! 0x182, a 4-byte header, then up to 15 f32, all joints' segments in
//! start-time order). The joints play the encoder's in-memory result once
//! the frames that carry a segment have arrived (the frames carry the real
//! numbers, so their stuffing and time are exact, but are not parsed).

use std::sync::Arc;

use mdlg_core::paper::{self, PaperParams};
use mdlg_core::poly::State;

use super::{at, frame_ns, push_ahead, Plan, Planned, Side, BASE_START_NS, DT_NS, LEAD_NS};
use crate::experiment::Setup;

/// Plans the paper method's frames and its joints.
pub(crate) fn plan(setup: &Setup) -> anyhow::Result<Plan> {
    let traj = &setup.traj;
    let phy = setup.phy;
    let mut frames = Vec::new();
    let mut sides = Vec::new();
    let (numbers, start_ns) = {
        let pe = Arc::new(paper::encode(traj, &PaperParams::default())?);
        let cost = pe.cost_of(|_| true);
        // Setup: the grown atoms as f32 samples in one setup transfer
        // (descriptor with length and CRC-32, then 61-byte chunks).
        let (setup, _) = mdlg_baselines::paper_frames(&pe)?;
        let setup_frames = setup.len() as u64;
        let mut t = 0u64;
        for f in setup {
            frames.push(Planned {
                at_ns: t,
                frame: f,
                deadline_ns: None,
                setup: true,
            });
            t += frame_ns(phy, &f);
        }
        let start = BASE_START_NS.max(t + 20 * DT_NS).div_ceil(DT_NS) * DT_NS;
        // Realtime: each segment's β and α in start-time order, 15 numbers
        // a frame, each frame needed when its first segment starts.
        let realtime = mdlg_baselines::paper_realtime_frames(&pe)?;
        let mut slot = 0u64;
        let mut coverage = Vec::with_capacity(realtime.len());
        for &(f, first) in &realtime {
            push_ahead(&mut frames, &mut slot, phy, f, at(start, first), LEAD_NS);
            coverage.push(first);
        }
        let seq = realtime.len();
        // Frame k makes the stream playable up to frame k+1's first segment.
        let mut cov: Vec<f64> = coverage.iter().skip(1).copied().collect();
        cov.push(f64::INFINITY);
        // Playable up to cov[first missing - 1]; store shifted so that
        // coverage[m] = playable-until when frames 0..m arrived.
        let mut until = vec![0.0];
        until.extend(cov);
        let until = Arc::new(until);
        let nframes = seq;
        for j in 0..6 {
            sides.push(Side::Paper {
                enc: pe.clone(),
                joint: j.min(pe.joints.len() - 1),
                covered: 0.0,
                coverage: until.clone(),
                setup_needed: setup_frames,
                setup_got: 0,
                got: vec![false; nframes],
                last: State {
                    p: traj.joint(j.min(traj.joints() - 1))[0],
                    v: 0.0,
                    a: 0.0,
                },
                underruns: 0,
            });
        }
        (cost.coefficients_and_beta as u64, start)
    };
    Ok(Plan::sorted(frames, numbers, start_ns, sides))
}
