//! An online stream: a planner hands samples to the master as it emits
//! them, running ahead of playback by the bounded delay the docs state
//! (`max_ticks` ticks plus the lead time); six interpreters play it through
//! a lossless queue, every joint to the end, on the stream's own segments,
//! which meet tol at every sample.

use std::collections::VecDeque;

mod common;

use common::Drives;
use joint_sim::Mode;
use mdlg_core::encoder::EncoderParams;
use mdlg_core::poly::Segment;
use mdlg_master::{Event, Master, MasterConfig};
use mdlg_wire::FdFrame;

const JOINTS: usize = 6;

fn q(j: usize, t: f64) -> f64 {
    let s = (t / 3.0).clamp(0.0, 1.0);
    0.3 * (j as f64 - 2.5) * (1.0 - (std::f64::consts::PI * s).cos())
        + 0.02 * (1.0 - (2.0 * std::f64::consts::PI * 3.0 * s).cos())
}

#[test]
fn an_online_stream_plays_to_the_end_within_tol() {
    let tol = 1e-5;
    let params = EncoderParams {
        tol,
        max_ticks: 250,
        ..EncoderParams::default()
    };
    let cfg = MasterConfig::default();
    let start_ns = 1_000_000_000u64;
    let mut master = Master::new(cfg, JOINTS as u8).unwrap();
    master.begin_online(&params, start_ns).unwrap();
    let mut drives = Drives::new(JOINTS);
    let n = 3000usize;
    let mut pushed = 0usize;
    let (mut down, mut up): (VecDeque<(u64, FdFrame)>, VecDeque<FdFrame>) = Default::default();
    let mut plays = Vec::new(); // (joint, stream time, reference)
    let mut played = false;
    // The planner runs ahead of playback by max_ticks ticks plus the lead.
    let ahead = f64::from(params.max_ticks) * 1e-3 + cfg.lead_ns as f64 * 1e-9 + 0.05;
    for now in (0..start_ns + 4_500_000_000).step_by(1_000_000) {
        let horizon = (now as f64 - start_ns as f64) * 1e-9 + ahead;
        while pushed <= n && pushed as f64 * 1e-3 <= horizon {
            let t = pushed as f64 * 1e-3;
            let qs: Vec<f64> = (0..JOINTS).map(|j| q(j, t)).collect();
            master.push_sample(now, t, &qs).unwrap();
            pushed += 1;
            if pushed > n {
                master.finish_online(now).unwrap();
            }
        }
        while let Some(tx) = master.poll_transmit(now) {
            down.push_back((tx.at_ns.max(now) + 100_000, tx.frame));
        }
        while down.front().is_some_and(|(at, _)| *at <= now) {
            let (at, f) = down.pop_front().unwrap();
            drives.deliver(at, &f);
        }
        let status = drives.tick(now, |i, j, tick| {
            if let (Mode::Playing, Some(s)) = (tick.mode, j.stream_time(now)) {
                if s >= 0.0 {
                    plays.push((i, s, tick.reference.p));
                }
            }
            assert!(
                !matches!(tick.mode, Mode::Stopping | Mode::Stopped),
                "joint {i} stopped at {now}"
            );
        });
        up.extend(status);
        while let Some(f) = up.pop_front() {
            let _ = master.on_frame(now, &f);
        }
        master.handle_timeout(now);
        while let Some(tx) = master.poll_transmit(now) {
            down.push_back((tx.at_ns.max(now) + 100_000, tx.frame));
        }
        while let Some(e) = master.poll_event() {
            assert!(
                !matches!(e, Event::UnderrunForeseen { .. } | Event::JointFault { .. }),
                "{e:?}"
            );
            played |= matches!(e, Event::AllPlayed { .. });
        }
    }
    assert!(played, "no AllPlayed event");
    assert!(drives.0.iter().all(|j| j.mode() == Mode::Finished));
    let frames = master.segment_frames().len() as u16;
    assert!(drives.0.iter().all(|j| j.next_seq() == frames));
    // The stream's segments meet tol at every sample, and the joints played them.
    let enc = master.encoded().unwrap();
    let segs = mdlg_core::encoder::segments(&enc.start, &enc.rows, None, 0.0);
    let at = |j: usize, t: f64| {
        let s: &Vec<Segment> = &segs[j];
        let i = s.partition_point(|g| g.t0 + g.dur <= t).min(s.len() - 1);
        s[i].eval(t).p
    };
    for j in 0..JOINTS {
        for k in 0..=n {
            let t = k as f64 * 1e-3;
            assert!(
                (at(j, t) - q(j, t)).abs() <= tol * (1.0 + 1e-9),
                "joint {j} sample {k}"
            );
        }
    }
    eprintln!(
        "{} rows in {frames} frames, {} ticks played",
        enc.rows.len(),
        plays.len()
    );
    assert!(plays.len() > 2900 * JOINTS);
    for &(j, s, p) in &plays {
        assert!(
            (p - at(j, s)).abs() <= 1e-9,
            "joint {j} at {s}: {p} vs {}",
            at(j, s)
        );
    }
}
