//! An operator's halt stops every joint along the path where the master
//! said (the master predicts where the stop ends); `resume` clears them and
//! a second stream plays to the end. An emergency stop reaches every joint.

mod common;

use common::Drives;
use joint_sim::Mode;
use mdlg_core::encoder::{Effort, EncoderParams};
use mdlg_core::Trajectory;
use mdlg_master::{Event, Master, MasterConfig};
use mdlg_wire::msg::Fault;
use mdlg_wire::FdFrame;

const JOINTS: usize = 3;

fn traj(scale: f64) -> Trajectory {
    let t: Vec<f64> = (0..=2000).map(|k| k as f64 * 1e-3).collect();
    let q = (0..JOINTS)
        .map(|j| {
            t.iter()
                .map(|&t| scale * (j as f64 + 1.0) * (1.0 - (std::f64::consts::PI * t / 2.0).cos()))
                .collect()
        })
        .collect();
    Trajectory::new(t, q).unwrap()
}

/// Runs the loop from `from` to `to` (1 ms ticks, 0.1 ms latency), calling
/// `act` before each tick; returns the events.
fn run(
    m: &mut Master,
    d: &mut Drives,
    from: u64,
    to: u64,
    mut act: impl FnMut(&mut Master, u64),
) -> Vec<(u64, Event)> {
    let mut events = Vec::new();
    let mut down: Vec<(u64, FdFrame)> = Vec::new();
    for now in (from..=to).step_by(1_000_000) {
        act(m, now);
        let mut out = Vec::new();
        while let Some(tx) = m.poll_transmit(now) {
            out.push((now + 100_000, tx.frame));
        }
        down.extend(out);
        for (at, f) in down.iter().filter(|(at, _)| *at <= now) {
            d.deliver(*at, f);
        }
        down.retain(|(at, _)| *at > now);
        for f in d.tick(now, |_, _, _| {}) {
            let _ = m.on_frame(now, &f);
        }
        m.handle_timeout(now);
        while let Some(tx) = m.poll_transmit(now) {
            down.push((now + 100_000, tx.frame));
        }
        while let Some(e) = m.poll_event() {
            events.push((now, e));
        }
    }
    events
}

#[test]
fn halt_stops_on_the_path_and_resume_takes_a_new_stream() {
    let p = EncoderParams {
        tol: 1e-5,
        effort: Effort::Fast,
        ..EncoderParams::default()
    };
    let mut m = Master::new(MasterConfig::default(), JOINTS as u8).unwrap();
    let mut d = Drives::new(JOINTS);
    let a = traj(0.2);
    m.play(&a, &p, 300_000_000).unwrap();
    let ev = run(&mut m, &mut d, 0, 2_000_000_000, |m, now| {
        if now == 1_300_000_000 {
            m.halt(now); // stream time 1.0 s
        }
    });
    let halting = ev.iter().find_map(|(_, e)| match e {
        Event::Halting { stream_time_s, .. } => Some(*stream_time_s),
        _ => None,
    });
    assert_eq!(halting, Some(1.0), "{ev:?}");
    let stop = ev
        .iter()
        .find_map(|(_, e)| match e {
            Event::StopCompleted { stream_time_s, .. } => Some(*stream_time_s),
            _ => None,
        })
        .expect("stop completed");
    assert!((stop - 1.125).abs() < 1e-9, "{stop}");
    // Every joint stands where the stream is at the predicted stream time.
    for (j, ip) in d.0.iter().enumerate() {
        assert_eq!(ip.mode(), Mode::Stopped);
        let k = (stop * 1e3).round() as usize;
        let want = a.joint(j)[k];
        assert!(
            (ip.reference().p - want).abs() < 1e-3,
            "joint {j}: {} vs {want}",
            ip.reference().p
        );
    }
    // A halted master takes no stream before `resume`.
    assert_eq!(
        m.play(&a, &p, 2_500_000_000).unwrap_err(),
        mdlg_master::MasterError::Halted
    );
    // Resume, then a second stream from where the arm stands.
    m.resume(2_000_000_000);
    assert!(!m.halted());
    let b = {
        let t: Vec<f64> = a.times().to_vec();
        let q = (0..JOINTS)
            .map(|j| {
                let p0 = d.0[j].reference().p;
                t.iter()
                    .map(|&t| p0 - 0.1 * (1.0 - (std::f64::consts::PI * t / 2.0).cos()))
                    .collect()
            })
            .collect();
        Trajectory::new(t, q).unwrap()
    };
    let mut frames = 0;
    let ev = run(&mut m, &mut d, 2_000_000_000, 5_000_000_000, |m, now| {
        if now == 2_010_000_000 {
            m.play(&b, &p, now + 300_000_000).unwrap();
            frames = m.segment_frames().len() as u16;
        }
    });
    assert!(
        ev.iter().any(|(_, e)| matches!(e, Event::AllPlayed { .. })),
        "{ev:?}"
    );
    for ip in &d.0 {
        assert_eq!(ip.mode(), Mode::Finished);
        assert_eq!(ip.next_seq(), frames);
    }
}

#[test]
fn an_emergency_stop_reaches_every_joint() {
    let p = EncoderParams {
        effort: Effort::Fast,
        ..EncoderParams::default()
    };
    let mut m = Master::new(MasterConfig::default(), JOINTS as u8).unwrap();
    let mut d = Drives::new(JOINTS);
    m.play(&traj(0.2), &p, 300_000_000).unwrap();
    let ev = run(&mut m, &mut d, 0, 1_500_000_000, |m, now| {
        if now == 1_000_000_000 {
            m.estop(now);
        }
    });
    for ip in &d.0 {
        assert!(matches!(ip.mode(), Mode::Stopping | Mode::Stopped));
        assert_eq!(ip.fault(), Fault::EmergencyStop);
    }
    let faults = ev
        .iter()
        .filter(|(_, e)| {
            matches!(
                e,
                Event::JointFault {
                    fault: Fault::EmergencyStop,
                    ..
                }
            )
        })
        .count();
    assert_eq!(faults, JOINTS, "{ev:?}");
    assert!(m.halted());
}
