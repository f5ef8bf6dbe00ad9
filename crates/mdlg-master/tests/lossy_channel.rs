//! A master and six interpreters through an in-memory channel that loses,
//! duplicates, reorders (by delay jitter, within a window) and delays frames
//! in both directions by seeded draws. Over 1,000 seeded runs on generated
//! trajectories: each joint plays every row exactly once, in order, within
//! tol of the trajectory, or all joints stop together on the path.
//!
//! "Every row once, in order" is checked on what the joints play: at every
//! tick each playing joint's reference equals the segment the stream
//! assigns to its own stream time (decoded here from the master's rows), so
//! a row lost, repeated or out of order shows. "Within tol" is checked on
//! those decoded segments at every sample of the trajectory.

use std::collections::BTreeMap;

mod common;

use common::Drives;
use joint_sim::Mode;
use mdlg_core::encoder::{Effort, EncoderParams, Spans};
use mdlg_core::poly::Segment;
use mdlg_core::Trajectory;
use mdlg_master::{Event, Master, MasterConfig};
use mdlg_wire::msg::{self, Message};
use mdlg_wire::FdFrame;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

const TICK_NS: u64 = 1_000_000;
const JOINTS: usize = 6;

/// An analytic multi-joint move: smooth start and end at rest, sums of
/// cosines in between, so the test knows q(t) between samples too.
#[derive(Clone)]
struct Move {
    dur: f64,
    amp: [[f64; 2]; JOINTS],
}

impl Move {
    fn new(rng: &mut Pcg64Mcg) -> Self {
        let dur = 1.0 + rng.random::<f64>() * 1.5;
        let amp = core::array::from_fn(|_| core::array::from_fn(|_| rng.random::<f64>() - 0.5));
        Self { dur, amp }
    }

    /// Position of joint `j` at time `t` [s] (held outside [0, dur]).
    fn q(&self, j: usize, t: f64) -> f64 {
        let s = (t / self.dur).clamp(0.0, 1.0);
        let a = &self.amp[j];
        // Each term is 0 with zero slope at both ends.
        // At most 0.2 rad from the start and about 8 rad/s² (a 1 s move):
        // an arm's, not a test's, acceleration.
        (1..=2)
            .map(|k| a[k - 1] * (1.0 - (2.0 * std::f64::consts::PI * k as f64 * s).cos()))
            .sum::<f64>()
            * 0.1
    }

    fn trajectory(&self) -> Trajectory {
        let n = (self.dur * 1e3).round() as usize;
        let t: Vec<f64> = (0..=n).map(|k| k as f64 * 1e-3).collect();
        let q = (0..JOINTS)
            .map(|j| t.iter().map(|&t| self.q(j, t)).collect())
            .collect();
        Trajectory::new(t, q).unwrap()
    }
}

/// The channel's misbehaviour for one run.
#[derive(Debug, Clone, Copy)]
struct Channel {
    loss: f64,
    dup: f64,
    /// Extra delay drawn uniformly from 0 ..= jitter, which reorders frames
    /// sent closer together than that [ns].
    jitter_ns: u64,
    base_ns: u64,
}

/// Frames in flight, by (arrival, order).
#[derive(Default)]
struct Flight {
    q: BTreeMap<(u64, u64), FdFrame>,
    n: u64,
}

impl Flight {
    fn send(&mut self, rng: &mut Pcg64Mcg, ch: &Channel, at: u64, f: FdFrame) {
        let copies = if rng.random::<f64>() < ch.dup { 2 } else { 1 };
        for _ in 0..copies {
            if rng.random::<f64>() < ch.loss {
                continue;
            }
            let d = ch.base_ns + (rng.random::<f64>() * ch.jitter_ns as f64) as u64;
            self.n += 1;
            self.q.insert((at + d, self.n), f);
        }
    }

    fn recv(&mut self, now: u64) -> Option<(u64, FdFrame)> {
        let (&k, _) = self.q.first_key_value()?;
        if k.0 > now {
            return None;
        }
        self.q.remove(&k).map(|f| (k.0, f))
    }
}

/// Each joint's segments, decoded from the master's rows.
fn segments(master: &Master) -> Vec<Vec<Segment>> {
    let enc = master.encoded().unwrap();
    mdlg_core::encoder::segments(&enc.start, &enc.rows, None, 0.0)
}

/// The position the stream assigns to stream time `s`.
fn expected(segs: &[Segment], s: f64) -> f64 {
    let i = segs
        .partition_point(|g| g.t0 + g.dur <= s)
        .min(segs.len() - 1);
    segs[i].eval(s).p
}

struct Outcome {
    finished: usize,
    stopped: usize,
    /// Largest |reference − the stream's segment at the joint's stream
    /// time| while playing, over joints.
    err_max: f64,
    /// Stream time at which each joint began to stop.
    stop_at: Vec<f64>,
    /// Stream times at which the stopped joints stand.
    rest: Vec<f64>,
    events: Vec<Event>,
    segment_frames: usize,
    acked: Vec<u16>,
    next_seq: Vec<u16>,
}

fn run(mv: &Move, traj: &Trajectory, params: &EncoderParams, seed: u64) -> Outcome {
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let ch = Channel {
        loss: [0.0, 0.02, 0.1, 0.2][(seed % 4) as usize],
        dup: 0.05,
        jitter_ns: [0, 300_000, 2_000_000][(seed / 4 % 3) as usize],
        base_ns: 50_000,
    };
    let mut master = Master::new(MasterConfig::default(), JOINTS as u8).unwrap();
    // The stream plays one lead time after the master begins, so the first
    // frames have their full lead time to arrive.
    let start_ns = MasterConfig::default().lead_ns;
    master.play(traj, params, start_ns).unwrap();
    let segs = segments(&master);
    // The guarantee, on the reconstructed signal at every sample.
    for (j, sj) in segs.iter().enumerate() {
        for (k, &t) in traj.times().iter().enumerate() {
            let e = (expected(sj, t) - traj.joint(j)[k]).abs();
            assert!(e <= params.tol * (1.0 + 1e-9), "joint {j} sample {k}: {e}");
        }
    }
    let mut drives = Drives::new(JOINTS);
    let (mut down, mut up) = (Flight::default(), Flight::default());
    let mut out = Outcome {
        finished: 0,
        stopped: 0,
        err_max: 0.0,
        stop_at: vec![f64::NAN; JOINTS],
        rest: vec![],
        events: vec![],
        segment_frames: master.segment_frames().len(),
        acked: vec![],
        next_seq: vec![],
    };
    let end = start_ns + ((mv.dur + 1.0) * 1e9) as u64;
    for now in (0..=end).step_by(TICK_NS as usize) {
        while let Some(tx) = master.poll_transmit(now) {
            down.send(&mut rng, &ch, tx.at_ns, tx.frame);
        }
        while let Some((at, f)) = down.recv(now) {
            drives.deliver(at, &f);
        }
        let status = drives.tick(now, |i, j, tick| match (tick.mode, j.stream_time(now)) {
            (Mode::Playing, Some(s)) if s >= 0.0 => {
                let e = (tick.reference.p - expected(&segs[i], s)).abs();
                out.err_max = out.err_max.max(e);
            }
            (Mode::Stopping | Mode::Stopped, Some(s)) if out.stop_at[i].is_nan() => {
                out.stop_at[i] = s;
            }
            _ => {}
        });
        for f in status {
            up.send(&mut rng, &ch, now, f);
        }
        while let Some((at, f)) = up.recv(now) {
            let _ = master.on_frame(at, &f);
        }
        master.handle_timeout(now);
        while let Some(tx) = master.poll_transmit(now) {
            down.send(&mut rng, &ch, tx.at_ns, tx.frame);
        }
        while let Some(e) = master.poll_event() {
            out.events.push(e);
        }
    }
    for j in &drives.0 {
        match j.mode() {
            Mode::Finished => out.finished += 1,
            Mode::Stopped => out.stopped += 1,
            _ => {}
        }
        out.next_seq.push(j.next_seq());
    }
    out.acked = master.acknowledged().to_vec();
    // Where on the path the stopped joints stand: the stream time s at
    // which q(s) is nearest to every joint's reference at once.
    if out.stopped > 0 {
        let refs: Vec<f64> = drives.0.iter().map(|j| j.reference().p).collect();
        let best = (0..=(mv.dur * 1e4) as usize)
            .map(|k| k as f64 * 1e-4)
            .map(|s| {
                let d = (0..JOINTS)
                    .map(|i| (refs[i] - mv.q(i, s)).abs())
                    .fold(0.0, f64::max);
                (d, s)
            })
            .fold((f64::INFINITY, 0.0), |a, b| if b.0 < a.0 { b } else { a });
        out.rest.push(best.0);
        out.rest.push(best.1);
    }
    out
}

#[test]
fn every_row_played_once_in_order_within_tol_or_all_stop_together_on_the_path() {
    let mut rng = Pcg64Mcg::seed_from_u64(2026);
    let (mut played, mut stopped) = (0, 0);
    let mut runs = 0;
    let mut rests = Vec::new();
    for m in 0..40 {
        let mv = Move::new(&mut rng);
        let traj = mv.trajectory();
        let tol = [1e-4, 1e-5][m % 2];
        let params = EncoderParams {
            tol,
            effort: Effort::Fast,
            spans: Spans::Shared,
            ..EncoderParams::default()
        };
        for k in 0..25 {
            let seed = (m * 25 + k) as u64;
            let o = run(&mv, &traj, &params, seed);
            runs += 1;
            // Between samples the segments follow the analytic move to
            // within the tolerance plus the sampling's own curvature term.
            let bound = tol * 1.01 + 1e-8;
            assert!(
                o.err_max <= bound,
                "seed {seed}: error {} > {bound}",
                o.err_max
            );
            if o.finished == JOINTS {
                // Every frame accepted by every joint, and the master knows.
                let n = o.segment_frames as u16;
                assert!(
                    o.next_seq.iter().all(|&s| s == n),
                    "seed {seed}: {:?}",
                    o.next_seq
                );
                assert!(
                    o.events
                        .iter()
                        .any(|e| matches!(e, Event::AllPlayed { .. })),
                    "seed {seed}"
                );
                played += 1;
            } else {
                assert_eq!(
                    o.stopped, JOINTS,
                    "seed {seed}: joints neither all finished nor all stopped"
                );
                let first = o.stop_at.iter().copied().fold(f64::INFINITY, f64::min);
                let last = o.stop_at.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                assert!(last - first <= 0.012, "seed {seed}: stops {:?}", o.stop_at);
                // On the path: one stream time explains every joint's rest.
                // A path stop keeps every joint on its segments; a joint
                // with nothing queued (frames lost before the start) stops
                // in joint space from its reference state, near rest there.
                assert!(
                    o.rest[0] <= 2e-4,
                    "seed {seed}: off the path by {} at s = {} (stops {:?}, events {:?})",
                    o.rest[0],
                    o.rest[1],
                    o.stop_at,
                    o.events
                );
                rests.push(o.rest[0]);
                stopped += 1;
            }
        }
    }
    assert!(runs >= 1000);
    // The channel is harsh enough to make some runs stop, mild enough that
    // most play out: both branches are exercised.
    assert!(played > runs / 2, "{played} of {runs} played");
    assert!(stopped > 0, "no run stopped");
    let worst = rests.iter().copied().fold(0.0, f64::max);
    eprintln!("{played} played, {stopped} stopped together, of {runs}; worst stop {worst:.2e} rad off the path");
}

#[test]
fn frames_a_master_never_takes_are_refused_without_effect() {
    let mut rng = Pcg64Mcg::seed_from_u64(5);
    let mv = Move::new(&mut rng);
    let mut master = Master::new(MasterConfig::default(), JOINTS as u8).unwrap();
    master
        .play(&mv.trajectory(), &EncoderParams::default(), 100_000_000)
        .unwrap();
    let seg = master.segment_frames()[0];
    let status = |joint: u8, next_seq: u8| {
        msg::encode(&Message::Status(msg::Status {
            joint,
            fault: msg::Fault::None,
            buffer: 0,
            next_seq,
            started: false,
            ended: false,
            position_urad: 0,
            following_error_nrad: 0,
            auth_rejected: 0,
        }))
        .unwrap()
    };
    // Its own segment frame echoed, a status of joint 7 of 6, bytes that
    // do not decode: refused. A status acknowledging frames never sent (a
    // joint still on an earlier stream): taken, its acknowledgement ignored.
    assert!(master.on_frame(0, &seg).is_err());
    assert!(master.on_frame(0, &status(7, 0)).is_err());
    assert!(master.on_frame(0, &status(2, 9)).is_ok());
    assert!(master
        .on_frame(0, &FdFrame::new(0x203, &[3, 99, 0, 0]).unwrap())
        .is_err());
    let s = master.stats();
    assert_eq!(
        (
            s.not_for_master,
            s.unknown_joint,
            s.ack_unsent,
            s.undecodable
        ),
        (1, 1, 1, 1)
    );
    assert_eq!(s.status_frames, 1);
    assert!(master.acknowledged().iter().all(|&a| a == 0));
    // Its fault is taken all the same.
    let mut faulty = status(2, 9);
    let mut d = faulty.data().to_vec();
    d[1] = msg::Fault::FollowingError as u8;
    faulty = FdFrame::new(faulty.id(), &d).unwrap();
    master.on_frame(0, &faulty).unwrap();
    assert!(master.halted());
}
