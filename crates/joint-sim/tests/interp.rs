//! The interpreter against the host decoder, the encoder's bound, and
//! faults: underrun, following error, emergency stop, full queue, bad
//! frames, clock drift; the drive model against a rigid inertia.

use joint_sim::clock::SyncClock;
use joint_sim::motor::{Axis, DriveParams, RigidLoad};
use joint_sim::{Config, Feedback, Interpreter, Limits, Mode, RxError};
use mdlg_core::encoder::{encode, play, EncoderParams, Spans};
use mdlg_core::read_csv_file;
use mdlg_wire::candump::parse_line;
use mdlg_wire::msg::{decode, encode as encode_msg, Command, Fault, Message};
use mdlg_wire::FdFrame;
use proptest::prelude::*;

const LOG: &str = include_str!("../../../assets/frames/pvt5.log");
const TOL: f64 = 6.98e-5;

/// The paper's PVT5 trajectory (the circle it reports).
fn pvt5() -> mdlg_core::Trajectory {
    read_csv_file(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/paper/PVT5.csv"
    ))
    .unwrap()
}

fn frames() -> Vec<(u64, FdFrame)> {
    LOG.lines()
        .map(|l| {
            let (t, _, f) = parse_line(l).unwrap();
            (t * 1000, f) // [ns]
        })
        .collect()
}

fn start_at() -> u64 {
    frames()
        .iter()
        .find_map(|(_, f)| match decode(f) {
            Ok(Message::Control {
                cmd: Command::Start,
                at_us,
            }) => Some(u64::from(at_us)),
            _ => None,
        })
        .unwrap()
}

/// Runs joint `j` over the log (optionally filtered) at 1 kHz with
/// feedback = reference (a perfect drive) and returns each tick's output.
fn run(j: u8, keep: impl Fn(usize, &FdFrame) -> bool, ticks: usize) -> Vec<joint_sim::Tick> {
    let mut ip: Interpreter<16> = Interpreter::new(Config {
        joint: j,
        ..Config::default()
    });
    let fr = frames();
    let mut k = 0;
    let mut out = Vec::new();
    for n in 0..ticks as u64 {
        let now = n * 1_000_000;
        while k < fr.len() && fr[k].0 <= now {
            if keep(k, &fr[k].1) {
                ip.on_frame(&fr[k].1, fr[k].0).unwrap();
            }
            k += 1;
        }
        let fb = out.last().map(|t: &joint_sim::Tick| Feedback {
            position: t.reference.p,
            velocity: t.reference.v,
            torque: 0.0,
        });
        out.push(ip.tick(now, fb));
    }
    out
}

#[test]
fn plays_exactly_what_the_host_decoder_rebuilds_and_meets_the_bound() {
    let tr = pvt5();
    let enc = encode(
        &tr,
        &EncoderParams {
            tol: TOL,
            ..EncoderParams::default()
        },
    )
    .unwrap();
    let at = start_at();
    let n = 14_000;
    let times: Vec<f64> = (0..n as u64)
        // The interpreter's own arithmetic: (master ns − start ns) · 1e-9.
        .map(|k| ((k * 1_000_000) as f64 - at as f64 * 1e3) * 1e-9)
        .filter(|&t| t >= 0.0)
        .collect();
    let host = play(&enc.start, &enc.rows, 0.0, &times);
    for j in 0..tr.joints() {
        let out = run(j as u8, |_, _| true, n);
        let played: Vec<f64> = out[out.len() - times.len()..]
            .iter()
            .map(|t| t.reference.p)
            .collect();
        for (i, (&a, &b)) in played.iter().zip(&host[j]).enumerate() {
            let end = enc.ticks() as f64 * enc.start.config.tick();
            if times[i] <= end {
                // Bit for bit except exactly on a row boundary, where the
                // joint plays the next row's start and the host decoder the
                // previous row's end (equal up to rounding).
                assert!(
                    (a - b).abs() <= 1e-12,
                    "joint {j} at t = {}: {a} vs {b}",
                    times[i]
                );
            }
        }
        // The bound on the joint's own rebuilt reference, at every sample
        // of the input trajectory (the samples fall on servo ticks).
        let col = tr.joint(j);
        for (i, &t) in tr.times().iter().enumerate() {
            let k = ((t * 1e6 + at as f64) / 1000.0).round() as usize;
            let e = (out[k].reference.p - col[i]).abs();
            assert!(e <= TOL, "joint {j} sample {i}: {e}");
        }
        assert_eq!(out.last().unwrap().mode, Mode::Finished);
        assert_eq!(out.last().unwrap().fault, Fault::None);
        // Continuity at every hand-off: no step larger than the motion.
        for w in out.windows(2) {
            let dp = (w[1].reference.p - w[0].reference.p).abs();
            assert!(dp <= 2.0 * 1e-3, "joint {j}: step {dp}");
        }
    }
}

#[test]
fn missing_segments_end_in_an_underrun_stop_without_a_jump() {
    // Drop the last segment frame: joint 1 (moving) runs out mid-move.
    let fr = frames();
    let last_seg = fr
        .iter()
        .rposition(|(_, f)| f.id() == mdlg_wire::msg::ID_SEGMENTS)
        .unwrap();
    let out = run(
        1,
        |k, f| {
            k != last_seg && f.id() != mdlg_wire::msg::ID_CONTROL
                || matches!(
                    decode(f),
                    Ok(Message::Control {
                        cmd: Command::Start,
                        ..
                    })
                )
        },
        14_000,
    );
    let i = out
        .iter()
        .position(|t| t.fault == Fault::Underrun)
        .expect("underrun detected");
    assert!(out[i..].iter().any(|t| t.mode == Mode::Stopped));
    let stop_lim = Config::default().stop;
    for w in out.windows(2) {
        assert!((w[1].reference.p - w[0].reference.p).abs() < 2e-3);
        assert!((w[1].reference.v - w[0].reference.v).abs() < 0.2);
    }
    // The stop: |a| ≤ A, |jerk| ≤ J (one tick's change of acceleration).
    for t in &out[i + 1..] {
        assert!(t.reference.a.abs() <= stop_lim.accel + 1e-9, "{t:?}");
    }
    for w in out[i..].windows(2) {
        let jerk = (w[1].reference.a - w[0].reference.a).abs() / 1e-3;
        assert!(jerk <= stop_lim.jerk * (1.0 + 1e-9), "jerk {jerk}");
    }
    let end = out.last().unwrap();
    assert_eq!((end.reference.v, end.reference.a), (0.0, 0.0));
}

#[test]
fn following_error_and_emergency_stop_are_controlled_stops_reported_in_status() {
    let mut ip: Interpreter<16> = Interpreter::new(Config {
        joint: 2,
        limits: Limits {
            following_error: 1e-3,
            ..Limits::default()
        },
        status_period_us: 5_000,
        ..Config::default()
    });
    let fr = frames();
    let mut k = 0;
    let mut fault_status = None;
    let mut prev = None::<f64>;
    for n in 0..8000u64 {
        let now = n * 1_000_000;
        while k < fr.len() && fr[k].0 <= now {
            ip.on_frame(&fr[k].1, fr[k].0).unwrap();
            k += 1;
        }
        // The drive lags by 2 mrad from t = 5 s.
        let r = ip.reference();
        let off = if now > 5_000_000_000 { 2e-3 } else { 0.0 };
        let t = ip.tick(
            now,
            Some(Feedback {
                position: r.p - off,
                velocity: r.v,
                torque: 0.0,
            }),
        );
        if let Some(p) = prev {
            assert!((t.reference.p - p).abs() < 2e-3);
        }
        prev = Some(t.reference.p);
        if let Some(f) = t.status {
            if let Ok(Message::Status(s)) = decode(&f) {
                if s.fault != Fault::None {
                    fault_status.get_or_insert(s);
                }
            }
        }
    }
    assert_eq!(ip.fault(), Fault::FollowingError);
    assert_eq!(ip.mode(), Mode::Stopped);
    let s = fault_status.expect("status reported the fault");
    assert_eq!(s.joint, 2);
    // Resume clears it; an emergency stop during a new stream's playback
    // stops with the e-stop limits.
    ip.on_frame(
        &encode_msg(&Message::Control {
            cmd: Command::Resume,
            at_us: 0,
        })
        .unwrap(),
        8_000_000_000,
    )
    .unwrap();
    assert_eq!((ip.mode(), ip.fault()), (Mode::Idle, Fault::None));
    ip.on_frame(
        &encode_msg(&Message::EmergencyStop { source: 0 }).unwrap(),
        8_000_001,
    )
    .unwrap();
    assert_eq!(ip.fault(), Fault::EmergencyStop);
}

/// The start record alone in frame 0, then one whole row per frame (valid
/// too), so that queue room is taken frame by frame.
fn one_row_per_frame(enc: &mdlg_core::encoder::Encoded) -> Vec<FdFrame> {
    let cfg = enc.start.config;
    let mut fr = vec![
        mdlg_wire::msg::pack_segments(0, Some(&enc.start), &cfg, &[])
            .unwrap()
            .0,
    ];
    for (k, r) in enc.rows.iter().enumerate() {
        let (f, n) =
            mdlg_wire::msg::pack_segments(k as u16 + 1, None, &cfg, core::slice::from_ref(r))
                .unwrap();
        assert_eq!(n, 1);
        fr.push(f);
    }
    fr
}

/// With per-joint spans a row carries only some joints: a joint's queue
/// holds its own segments, and a frame without any of them needs no room.
#[test]
fn per_joint_rows_take_queue_room_only_for_their_joints() {
    let tr = pvt5();
    let enc = encode(
        &tr,
        &EncoderParams {
            tol: 1e-5,
            max_ticks: 40,
            spans: Spans::PerJoint,
            ..EncoderParams::default()
        },
    )
    .unwrap();
    let cfg = enc.start.config;
    assert!(
        enc.rows
            .iter()
            .any(|r| r.members != (1u8 << cfg.joints) - 1),
        "some row leaves a joint out"
    );
    let fr = one_row_per_frame(&enc);
    for j in 0..cfg.joints {
        let mut ip: Interpreter<3> = Interpreter::new(Config {
            joint: j,
            ..Config::default()
        });
        ip.on_frame(&fr[0], 0).unwrap();
        let mut mine = 0;
        for (k, r) in enc.rows.iter().enumerate() {
            let has = r.members >> j & 1 == 1;
            let res = ip.on_frame(&fr[k + 1], 0);
            if has && mine == 3 {
                assert!(matches!(res, Err(RxError::QueueFull { free: 0, rows: 1 })));
                break;
            }
            res.unwrap();
            mine += usize::from(has);
            assert_eq!(ip.queued(), mine, "joint {j} after row {k}");
        }
    }
}

#[test]
fn full_queue_and_bad_frames_lose_nothing_accepted() {
    let mut ip: Interpreter<2> = Interpreter::new(Config::default());
    // The PVT5 stream as one row per frame (whole-row frames are valid
    // too), so that queue capacity is reached frame by frame.
    let tr = pvt5();
    let enc = encode(
        &tr,
        &EncoderParams {
            tol: 1e-4,
            // Short rows, each small enough for one frame, every row
            // carrying every joint.
            max_ticks: 20,
            spans: Spans::Shared,
            ..EncoderParams::default()
        },
    )
    .unwrap();
    assert!(enc.rows.len() >= 5);
    let fr = one_row_per_frame(&enc);
    ip.on_frame(&fr[0], 0).unwrap();
    ip.on_frame(&fr[1], 1).unwrap();
    ip.on_frame(&fr[2], 2).unwrap();
    assert_eq!(ip.queued(), 2);
    assert!(matches!(
        ip.on_frame(&fr[3], 3),
        Err(RxError::QueueFull { free: 0, rows: 1 })
    ));
    assert_eq!(ip.queued(), 2);
    // A corrupted copy of the next frame: refused, queue unchanged.
    let mut d = fr[3].data().to_vec();
    let l = d.len();
    d[l - 1] ^= 0x01;
    let bad = FdFrame::new(fr[3].id(), &d).unwrap();
    let mut ip2: Interpreter<8> = Interpreter::new(Config::default());
    for f in &fr[..3] {
        ip2.on_frame(f, 0).unwrap();
    }
    assert!(matches!(ip2.on_frame(&bad, 0), Err(RxError::Decode(_))));
    assert_eq!(ip2.queued(), 2);
    ip2.on_frame(&fr[3], 0).unwrap();
    assert_eq!(ip2.queued(), 3);
    // A repetition of an accepted frame: ignored. A frame ahead of a gap:
    // refused (the master resends from the joint's acknowledged seq).
    ip2.on_frame(&fr[1], 0).unwrap();
    assert_eq!(ip2.queued(), 3);
    let mut ahead = fr[4].data().to_vec();
    ahead[0] = 9; // seq 9 while 4 is expected
    let ahead = FdFrame::new(fr[4].id(), &ahead).unwrap();
    assert!(matches!(ip2.on_frame(&ahead, 0), Err(RxError::Decode(_))));
    assert_eq!(ip2.queued(), 3);
}

#[test]
fn joints_with_drifting_clocks_play_the_same_instant() {
    // Two joints, clocks at +200 ppm and −200 ppm, syncs every 100 ms that
    // arrive 0 … 20 µs later than stamped (queued behind other frames):
    // their estimates of master time at one physical instant.
    let mut a = SyncClock::new();
    let mut b = SyncClock::new();
    let la = |m: f64| (m * (1.0 + 200e-6)) as u64;
    let lb = |m: f64| (m * (1.0 - 200e-6) + 1.234e9) as u64;
    let mut x = 7u64;
    let mut late = || {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((x >> 33) % 20_000) as f64
    };
    let (mut worst_ab, mut worst_m) = (0.0f64, 0.0f64);
    for k in 0..600u64 {
        let m = (k * 100_000_000) as f64; // [ns]
        a.sync(k * 100_000_000, la(m + late()));
        b.sync(k * 100_000_000, lb(m + late()));
        if k > 2 * joint_sim::clock::WINDOW as u64 {
            for d in [1e6, 50e6, 99e6] {
                let t = m + d;
                let (ea, eb) = (a.master_ns(la(t)), b.master_ns(lb(t)));
                worst_ab = worst_ab.max((ea - eb).abs());
                worst_m = worst_m.max((ea - t).abs()).max((eb - t).abs());
            }
        }
    }
    eprintln!(
        "clocks at ±200 ppm, sync every 100 ms, 0-20 µs late: joints disagree by at most {:.2} µs, off master by at most {:.2} µs",
        worst_ab * 1e-3,
        worst_m * 1e-3
    );
    // Stated bound: 15 µs for syncs up to 20 µs late, every one of them
    // late by a random amount (on a real bus most syncs arrive on time and
    // the error is far smaller: see the circle report's clock_err_max_us).
    assert!(worst_ab < 15_000.0, "joints disagree by {worst_ab} ns");
    assert!(worst_m < 15_000.0, "off master by {worst_m} ns");
}

#[test]
fn drive_tracks_the_reference_on_a_rigid_inertia() {
    // Axis 2 of the IRB 4600 on its estimated inertia follows the PVT5
    // joint-2 reference played by the interpreter.
    let j = 1usize;
    let load = joint_sim::motor::IRB4600_LOAD_INERTIA[j];
    let params = DriveParams::irb4600(j, load);
    let mut axis = Axis::new(params, load);
    let out = run(j as u8, |_, _| true, 14_000);
    let mut plant = RigidLoad {
        inertia: load,
        q: out[0].reference.p,
        v: 0.0,
    };
    let mut worst = 0.0f64;
    let sub = 8; // 125 µs control period inside each 1 ms tick
    let dt = 1e-3 / f64::from(sub);
    for t in &out {
        for s in 0..sub {
            let tau = f64::from(s) * dt;
            let r = mdlg_core::poly::State {
                p: t.reference.p + t.reference.v * tau + 0.5 * t.reference.a * tau * tau,
                v: t.reference.v + t.reference.a * tau,
                a: t.reference.a,
            };
            let o = axis.control(r, plant.q, 0.0, dt);
            plant.step(&axis, o.torque, dt, 4);
        }
        worst = worst.max((plant.q - t.reference.p).abs());
    }
    // With velocity and acceleration feed-forward the following error stays
    // well under a milliradian.
    eprintln!("axis 2 on a rigid {load} kg·m² inertia: max following error {worst:.3e} rad");
    assert!(worst < 1e-3, "following error {worst} rad");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]
    #[test]
    fn random_frames_never_panic_or_produce_nan(
        seq in proptest::collection::vec((0u16..0x300, proptest::collection::vec(any::<u8>(), 0..64)), 1..40)
    ) {
        let mut ip: Interpreter<4> = Interpreter::new(Config::default());
        let mut now = 0u64;
        for (id, data) in seq {
            if let Ok(f) = FdFrame::padded(id, &data) {
                let _ = ip.on_frame(&f, now);
            }
            let t = ip.tick(now, Some(Feedback::default()));
            prop_assert!(t.reference.p.is_finite() && t.reference.v.is_finite() && t.reference.a.is_finite());
            now += 1_000_000;
        }
    }
}

/// The host playback prints the line `firmware/joint-fw/expected.txt` holds;
/// CI runs the firmware under QEMU and compares its output with the same
/// file, so host and Cortex-M3 agree bit for bit (both use IEEE-754 binary64
/// with round-to-nearest and the same operation order; the M3's double
/// arithmetic is software, correctly rounded).
#[test]
fn host_playback_matches_the_firmware_line() {
    let p = joint_sim::checksum::play_log::<6>(LOG, 1000, 60_000);
    let line = format!("checksum 0x{:08x} samples {}", p.checksum, p.samples);
    let expected = include_str!("../../../firmware/joint-fw/expected.txt");
    assert_eq!(line, expected.trim());
    assert_eq!(p.rejected, 0);
}

/// A whole stream's frames arriving at once, more than the joint keeps
/// undecoded ([`joint_sim::interp::PENDING_FRAMES`]): the oldest are
/// decoded early to make room, and the joint still plays exactly what the
/// host decoder rebuilds. Then the same frames one per tick, and one every
/// second and third tick: the same references, bit for bit.
#[test]
fn frames_in_a_burst_or_one_per_tick_play_the_host_decoders_segments() {
    let tr = pvt5();
    let enc = encode(
        &tr,
        &EncoderParams {
            tol: 1e-7,
            ..EncoderParams::default()
        },
    )
    .unwrap();
    let mut frames = Vec::new();
    mdlg_wire::msg::pack_stream(&enc.start, &enc.rows, |f| frames.push(f)).unwrap();
    assert!(
        frames.len() > 2 * joint_sim::interp::PENDING_FRAMES,
        "{} frames",
        frames.len()
    );
    let start_ns = 100_000_000u64;
    let n = 14_200usize;
    let times: Vec<f64> = (0..n as u64)
        .map(|k| ((k * 1_000_000) as f64 - start_ns as f64) * 1e-9)
        .filter(|&t| t >= 0.0)
        .collect();
    let host = play(&enc.start, &enc.rows, 0.0, &times);
    let end = enc.ticks() as f64 * enc.start.config.tick();
    for j in 0..tr.joints() {
        let mut played = Vec::new();
        // All at once, then one frame every 1, 2 and 3 ticks (a row parsed
        // ahead in a tick without a frame is taken back when the next
        // frame's check needs the scratch).
        for every in [0u64, 1, 2, 3] {
            let burst = every == 0;
            let mut ip: Interpreter<512> = Interpreter::new(Config {
                joint: j as u8,
                status_period_us: 0,
                ..Config::default()
            });
            let start = encode_msg(&Message::Control {
                cmd: Command::Start,
                at_us: (start_ns / 1000) as u32,
            })
            .unwrap();
            let mut next = 0;
            let mut out = Vec::new();
            for k in 0..n as u64 {
                let now = k * 1_000_000;
                let take = match every {
                    0 => frames.len(),
                    e if k % e == 0 => 1,
                    _ => 0,
                };
                for f in frames.iter().skip(next).take(take) {
                    ip.on_frame(f, now).unwrap();
                }
                next = (next + take).min(frames.len());
                if k == 0 {
                    ip.on_frame(&start, now).unwrap();
                    ip.on_frame(
                        &encode_msg(&Message::Control {
                            cmd: Command::End,
                            at_us: 0,
                        })
                        .unwrap(),
                        now,
                    )
                    .unwrap();
                }
                out.push(ip.tick(now, None).reference.p);
            }
            let out = out[out.len() - times.len()..].to_vec();
            for (i, (&a, &b)) in out.iter().zip(&host[j]).enumerate() {
                if times[i] <= end {
                    assert!(
                        (a - b).abs() <= 1e-12,
                        "joint {j} burst {burst} t = {}: {a} vs {b}",
                        times[i]
                    );
                }
            }
            played.push(out);
        }
        for (i, p) in played.iter().enumerate().skip(1) {
            assert_eq!(&played[0], p, "joint {j}: burst and trickle {i} differ");
        }
    }
}

/// Ticks that do not keep one period (jittered, repeated, skipped, then a
/// jump to the end of `u64` time): every reference is the one a joint
/// that never ticked before computes at that instant, bit for bit, so the
/// host's look-ahead over the coming ticks never hands out a state for
/// another τ.
#[test]
fn irregular_ticks_play_each_instants_own_reference() {
    let mut loaded: Interpreter<16> = Interpreter::new(Config {
        joint: 2,
        ..Config::default()
    });
    for (t, f) in frames() {
        if f.id() != mdlg_wire::msg::ID_TIME_SYNC {
            loaded.on_frame(&f, t).unwrap();
        }
    }
    let mut x = 0x2545_F491_4F6C_DD1Du64;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let mut ip = loaded.clone();
    let mut now = start_at() * 1000 - 3_000_000;
    let mut playing = 0;
    let bits = |t: &joint_sim::Tick| {
        let r = t.reference;
        [r.p.to_bits(), r.v.to_bits(), r.a.to_bits()]
    };
    for n in 0..14_000 {
        let got = ip.tick(now, None);
        let fresh = loaded.clone().tick(now, None);
        assert_eq!(got.mode, fresh.mode, "tick {n} at {now} ns");
        assert_eq!(bits(&got), bits(&fresh), "tick {n} at {now} ns");
        playing += usize::from(got.mode == Mode::Playing);
        now += match next() % 10 {
            0 => 1_000_000 + next() % 2_000 - 1_000,
            1 => 0,
            2 => 2_000_000,
            _ => 1_000_000,
        };
    }
    assert!(playing > 10_000, "{playing} ticks played");
    let last = ip.tick(u64::MAX, None);
    assert_eq!(bits(&last), bits(&loaded.clone().tick(u64::MAX, None)));
    assert_eq!(last.mode, Mode::Finished);
}
