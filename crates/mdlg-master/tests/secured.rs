//! The secured mode end to end between `Master` and `joint-sim` joints:
//! the same references as without it; unsecured, replayed and
//! other-session frames refused before they are parsed.

mod common;

use common::Drives;
use joint_sim::Mode;
use mdlg_core::encoder::{Effort, EncoderParams};
use mdlg_core::Trajectory;
use mdlg_master::{Event, Master, MasterConfig};
use mdlg_secure::Key;
use mdlg_wire::FdFrame;

const JOINTS: usize = 3;
const KEY: Key = Key(*b"arm-key-0123456!");

fn traj() -> Trajectory {
    let t: Vec<f64> = (0..=1500).map(|k| k as f64 * 1e-3).collect();
    let q = (0..JOINTS)
        .map(|j| {
            t.iter()
                .map(|&t| 0.2 * (j as f64 + 1.0) * (1.0 - (std::f64::consts::PI * t / 1.5).cos()))
                .collect()
        })
        .collect();
    Trajectory::new(t, q).unwrap()
}

struct Run {
    /// Every joint's reference position, per tick.
    refs: Vec<[f64; JOINTS]>,
    /// Every frame the master sent, with its arrival instant.
    sent: Vec<(u64, FdFrame)>,
    events: Vec<Event>,
}

/// Time from handing `f` over to its delivery: the default link's delays
/// and the frame's time on the bus.
fn link_ns(f: &FdFrame) -> u64 {
    let l = MasterConfig::default().link;
    l.tx_delay_ns + l.phy.frame_ns(f).unwrap() - l.phy.nominal_ns(3) + l.rx_delay_ns
}

/// Plays the master's stream to the drives, 1 ms ticks, for 2.2 s.
fn run(m: &mut Master, d: &mut Drives) -> Run {
    let mut out = Run {
        refs: Vec::new(),
        sent: Vec::new(),
        events: Vec::new(),
    };
    let mut down: Vec<(u64, FdFrame)> = Vec::new();
    for now in (0..=2_200_000_000u64).step_by(1_000_000) {
        for (at, f) in down.iter().filter(|(at, _)| *at <= now) {
            d.deliver(*at, f);
        }
        down.retain(|(at, _)| *at > now);
        let mut refs = [0.0; JOINTS];
        for f in d.tick(now, |i, ip, _| refs[i] = ip.reference().p) {
            let _ = m.on_frame(now, &f);
        }
        out.refs.push(refs);
        m.handle_timeout(now);
        while let Some(tx) = m.poll_transmit(now) {
            // Delivered when the frame has crossed the link (so a longer
            // secured sync arrives later, as its stamp says).
            let at = now + link_ns(&tx.frame);
            down.push((at, tx.frame));
            out.sent.push((at, tx.frame));
        }
        while let Some(e) = m.poll_event() {
            out.events.push(e);
        }
    }
    out
}

fn params() -> EncoderParams {
    EncoderParams {
        tol: 1e-5,
        effort: Effort::Fast,
        ..EncoderParams::default()
    }
}

fn secured_drives(floor: u32) -> Drives {
    let mut d = Drives::new(JOINTS);
    for j in &mut d.0 {
        j.secure(KEY, floor);
    }
    d
}

#[test]
fn a_secured_stream_plays_as_the_plain_one() {
    let a = traj();
    let mut plain = Master::new(MasterConfig::default(), JOINTS as u8).unwrap();
    plain.play(&a, &params(), 300_000_000).unwrap();
    let mut pd = Drives::new(JOINTS);
    let p = run(&mut plain, &mut pd);

    let mut m = Master::new(MasterConfig::default(), JOINTS as u8).unwrap();
    m.secure(0, KEY, 1, *b"nonce-01").unwrap();
    m.play(&a, &params(), 300_000_000).unwrap();
    let mut sd = secured_drives(0);
    let s = run(&mut m, &mut sd);

    assert!(
        s.events
            .iter()
            .any(|e| matches!(e, Event::AllPlayed { .. })),
        "{:?}",
        s.events
    );
    // The same segments; playback differs only by the syncs' stamps, which
    // are timed on the frame before its MAC bits change its stuffing (a few
    // stuff bits, 0.2 µs each, at ≤ 1.3 rad/s): within 5 µrad.
    let worst = p
        .refs
        .iter()
        .zip(&s.refs)
        .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
        .fold(0.0, f64::max);
    assert!(worst < 5e-6, "{worst}");
    let moved = s.refs.iter().map(|r| r[2].abs()).fold(0.0, f64::max);
    assert!(moved > 0.5, "{moved}");
    for ip in &sd.0 {
        assert_eq!(ip.mode(), Mode::Finished);
        let st = ip.auth_stats().unwrap();
        assert_eq!(st.rejected, 0);
        // The announcement's two repetitions are recognised as such.
        assert_eq!(st.stale_sessions, 0);
        assert_eq!(ip.session_floor(), Some(1));
    }
    assert_eq!(m.stats().auth_rejected, 0);
    assert!(m.stats().status_frames > 0);
    // Every frame on the bus carries the trailer: none is a plain frame.
    for (_, f) in &s.sent {
        assert!(mdlg_wire::msg::decode(f).is_err(), "{f:?}");
    }
}

#[test]
fn unsecured_replayed_and_old_session_frames_are_refused() {
    let a = traj();
    // Plain frames to secured joints: nothing is taken.
    let mut plain = Master::new(MasterConfig::default(), JOINTS as u8).unwrap();
    plain.play(&a, &params(), 300_000_000).unwrap();
    let mut d = secured_drives(0);
    let p = run(&mut plain, &mut d);
    for ip in &d.0 {
        assert_eq!(ip.mode(), Mode::Idle);
        let st = ip.auth_stats().unwrap();
        assert_eq!(st.accepted, 0);
        // All but the frames of the last tick, never delivered.
        assert!(st.rejected as usize + 3 >= p.sent.len(), "{st:?}");
        assert_eq!(ip.reference().p, 0.0);
    }

    // A recorded session 1, replayed whole to joints that have held it
    // (their floor is 1, as after a reboot): nothing is taken.
    let mut m = Master::new(MasterConfig::default(), JOINTS as u8).unwrap();
    m.secure(0, KEY, 1, *b"nonce-01").unwrap();
    m.play(&a, &params(), 300_000_000).unwrap();
    let mut held = secured_drives(0);
    let rec = run(&mut m, &mut held);
    let mut rebooted = secured_drives(1);
    for (at, f) in &rec.sent {
        rebooted.deliver(*at, f);
    }
    for ip in &rebooted.0 {
        assert_eq!(ip.mode(), Mode::Idle);
        let st = ip.auth_stats().unwrap();
        assert_eq!(st.accepted, 0);
        assert_eq!(st.stale_sessions, 3);
        assert_eq!(st.rejected as usize + 3, rec.sent.len());
    }

    // Within the session: each frame delivered twice; every second copy is
    // refused, and the stream plays as before.
    let mut m = Master::new(MasterConfig::default(), JOINTS as u8).unwrap();
    m.secure(0, KEY, 1, *b"nonce-01").unwrap();
    m.play(&a, &params(), 300_000_000).unwrap();
    let mut d = secured_drives(0);
    let mut twice = 0;
    let mut down: Vec<(u64, FdFrame)> = Vec::new();
    for now in (0..=2_200_000_000u64).step_by(1_000_000) {
        for (at, f) in down.iter().filter(|(at, _)| *at <= now) {
            d.deliver(*at, f);
            for ip in &mut d.0 {
                // A copy of the announcement is harmless (its repetition);
                // a copy of any other frame is a replay.
                let again = ip.on_frame(f, *at);
                if f.id() == mdlg_secure::ID_SESSION {
                    assert!(again.is_ok());
                } else {
                    assert!(again.is_err(), "a replay is refused");
                }
            }
            twice += 1;
        }
        down.retain(|(at, _)| *at > now);
        for f in d.tick(now, |_, _, _| {}) {
            let _ = m.on_frame(now, &f);
            // A status frame replayed to the master is refused too.
            assert!(m.on_frame(now, &f).is_err());
        }
        m.handle_timeout(now);
        while let Some(tx) = m.poll_transmit(now) {
            down.push((now + 100_000, tx.frame));
        }
    }
    assert!(twice > 20);
    for ip in &d.0 {
        assert_eq!(ip.mode(), Mode::Finished);
    }
    assert_eq!(m.stats().auth_rejected, m.stats().status_frames);
}
