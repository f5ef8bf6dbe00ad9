//! The paper's method as published (`mdlg_core::paper`): its grown atoms
//! travel first as one setup transfer (0x080, f32 samples), its α and β as
//! f32 in 64-byte frames ahead of need (0x182: a 4-byte header, sequence
//! number and count, then up to 15 numbers, all joints' segments in
//! start-time order). The joints play the encoder's in-memory result once
//! the frames that carry a segment have arrived (the frames are sized, sent
//! and timed, not parsed).
//!
//! `mdlg compare` frames the same numbers differently (`baselines::paper_frames`:
//! 0x1E0 + joint, no header, joint by joint), as a transfer with no
//! deadlines; this one is scheduled against playback.

use std::sync::Arc;

use mdlg_core::paper::{self, PaperParams};
use mdlg_core::poly::State;
use mdlg_wire::FdFrame;

use super::{
    at, frame_ns, push_ahead, Plan, Planned, Side, BASE_START_NS, DT_NS, ID_PAPER, LEAD_NS,
};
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
        let (setup, _) = crate::baselines::paper_frames(&pe)?;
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
        // Realtime: each segment's α (and β) in start-time order.
        let mut segs: Vec<(f64, usize)> = Vec::new();
        for pj in &pe.joints {
            let mut st = 0.0;
            for s in &pj.segments {
                segs.push((st, s.alpha.len() + 1));
                st += s.beta * pj.t_s;
            }
        }
        segs.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut coverage = Vec::new();
        let mut numbers_in = 0usize;
        let mut frame_first: Option<f64> = None;
        let mut seq = 0u16;
        let mut slot = 0u64;
        let mut flush = |first: f64, count: usize, seq: &mut u16, frames: &mut Vec<Planned>| {
            let mut d = [0u8; 64];
            d[..2].copy_from_slice(&seq.to_le_bytes());
            d[2] = count as u8;
            let f = FdFrame::padded(ID_PAPER, &d[..4 + 4 * count]).expect("≤ 64 bytes");
            let needed = at(start, first);
            push_ahead(frames, &mut slot, phy, f, needed, LEAD_NS);
            *seq += 1;
        };
        for &(st, cnt) in &segs {
            let mut left = cnt;
            while left > 0 {
                let first = *frame_first.get_or_insert(st);
                let take = left.min(15 - numbers_in);
                numbers_in += take;
                left -= take;
                if numbers_in == 15 {
                    coverage.push(first);
                    flush(first, 15, &mut seq, &mut frames);
                    numbers_in = 0;
                    frame_first = None;
                }
            }
        }
        if numbers_in > 0 {
            coverage.push(frame_first.unwrap_or(0.0));
            flush(
                frame_first.unwrap_or(0.0),
                numbers_in,
                &mut seq,
                &mut frames,
            );
        }
        // Frame k makes the stream playable up to frame k+1's first segment.
        let mut cov: Vec<f64> = coverage.iter().skip(1).copied().collect();
        cov.push(f64::INFINITY);
        // Playable up to cov[first missing - 1]; store shifted so that
        // coverage[m] = playable-until when frames 0..m arrived.
        let mut until = vec![0.0];
        until.extend(cov);
        let until = Arc::new(until);
        let nframes = seq as usize;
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
