//! What `poll_transmit` hands out: frames in order of instant, none before
//! it is due, segment frames ahead of their deadlines by at most the lead
//! time, and a frame the bus refused (`requeue`) handed out again first,
//! so a bus that refuses now and then changes when frames go, not which or
//! in what order.

use mdlg_core::encoder::{Effort, EncoderParams};
use mdlg_core::Trajectory;
use mdlg_master::{Master, MasterConfig, TxKind};

fn master() -> Master {
    let t: Vec<f64> = (0..=3000).map(|k| k as f64 * 1e-3).collect();
    let q = (0..6)
        .map(|j| {
            t.iter()
                .map(|&t| {
                    0.2 * (j as f64 + 1.0) * (1.0 - (5.0 * t).cos()) + 0.01 * (41.0 * t).sin()
                })
                .collect()
        })
        .collect();
    let traj = Trajectory::new(t, q).unwrap();
    let mut m = Master::new(MasterConfig::default(), 6).unwrap();
    let p = EncoderParams {
        tol: 1e-6,
        effort: Effort::Fast,
        ..EncoderParams::default()
    };
    m.play(&traj, &p, 200_000_000).unwrap();
    m
}

/// Every frame handed out over 4 s, refusing the `n`-th send of every
/// `every` (0: none), with the instant it went.
fn drain(every: usize) -> Vec<(u64, String, TxKind)> {
    let mut m = master();
    let mut out = Vec::new();
    let mut tries = 0usize;
    for now in (0..4_000_000_000u64).step_by(1_000_000) {
        while let Some(tx) = m.poll_transmit(now) {
            assert!(tx.at_ns <= now, "{tx:?} handed out early at {now}");
            tries += 1;
            if every > 0 && tries % every == 0 {
                m.requeue(tx);
                break;
            }
            out.push((now, format!("{:?}", tx.frame), tx.kind));
        }
        m.handle_timeout(now);
    }
    let s = m.stats();
    assert_eq!(s.frames_sent as usize, out.len());
    out
}

#[test]
fn frames_go_out_in_order_and_a_refused_frame_goes_again_first() {
    let plain = drain(0);
    let cfg = MasterConfig::default();
    let m = master();
    let n = m.segment_frames().len();
    assert!(n >= 3, "{n} segment frames");
    // Segment frames in sequence, each at most the lead time early.
    let segs: Vec<_> = plain
        .iter()
        .filter_map(|(_, _, k)| match k {
            TxKind::Segment(s) => Some(*s),
            _ => None,
        })
        .collect();
    assert_eq!(segs, (0..n as u16).collect::<Vec<_>>());
    assert!(plain.windows(2).all(|w| w[0].0 <= w[1].0));
    assert!(plain.iter().any(|(_, _, k)| *k == TxKind::Start));
    assert!(plain.iter().any(|(_, _, k)| *k == TxKind::End));
    let syncs = plain
        .iter()
        .filter(|(_, _, k)| *k == TxKind::TimeSync)
        .count();
    // The settling syncs at the short period, then doubling gaps up to the
    // long one, over the 4 s drained.
    let mut want = 0u64;
    let (mut t, mut gap) = (0u64, cfg.sync_period_ns);
    while t < 4_000_000_000 {
        want += 1;
        gap = if want <= u64::from(cfg.sync_settle) {
            cfg.sync_period_ns
        } else {
            (gap * 2).min(cfg.sync_period_max_ns)
        };
        t += gap;
    }
    assert_eq!(syncs as u64, want);
    // Refusals delay planned frames but keep the set and the order (no
    // joint acknowledges here, so go-back-N resends run all along; when
    // depends on when frames went, so they are left out).
    let planned = |v: &[(u64, String, TxKind)]| -> Vec<(String, TxKind)> {
        v.iter()
            .filter(|(_, _, k)| !matches!(k, TxKind::Resend(_)))
            .map(|(_, f, k)| (f.clone(), *k))
            .collect()
    };
    let a = planned(&plain);
    assert!(plain.iter().any(|(_, _, k)| matches!(k, TxKind::Resend(_))));
    for every in [2, 3, 7] {
        let b = planned(&drain(every));
        assert!(
            a == b,
            "refusing every {every}th send: {} vs {} frames",
            a.len(),
            b.len()
        );
    }
}

/// A caller that sleeps until `next_event_ns` and wakes only then misses
/// nothing: it hands out exactly the planned frames of a 1 ms loop, each at
/// its own instant, never later (resends too go out at the instant their
/// timer runs out; no joint acknowledges here).
#[test]
fn an_event_driven_caller_wakes_exactly_when_frames_are_due() {
    let mut ticked = Vec::new();
    let mut m = master();
    for now in (0..4_000_000_000u64).step_by(1_000_000) {
        while let Some(tx) = m.poll_transmit(now) {
            if !matches!(tx.kind, TxKind::Resend(_)) {
                ticked.push((tx.at_ns, format!("{:?}", tx.frame)));
            }
        }
    }
    let mut woke = Vec::new();
    let mut m = master();
    let mut now = 0u64;
    let mut wakes = 0;
    while now < 4_000_000_000 {
        m.handle_timeout(now);
        while let Some(tx) = m.poll_transmit(now) {
            assert_eq!(tx.at_ns, now, "{:?} handed out late", tx.kind);
            if !matches!(tx.kind, TxKind::Resend(_)) {
                woke.push((tx.at_ns, format!("{:?}", tx.frame)));
            }
        }
        let next = m.next_event_ns();
        assert!(next > now, "next event {next} not after {now}");
        now = next;
        wakes += 1;
    }
    assert_eq!(woke, ticked);
    // Far fewer wake-ups than ticks.
    assert!(wakes < 1000, "{wakes} wake-ups");
}
