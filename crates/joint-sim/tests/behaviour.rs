//! The interpreter's contract on random segment chains and on each
//! predicate, and the drive's step and ramp responses.

use joint_sim::motor::{Axis, DriveParams, RigidLoad, IRB4600_LOAD_INERTIA};
use joint_sim::{Config, Feedback, Interpreter, Limits, Mode};
use mdlg_core::poly::{Continuity, State, MAX_BUBBLES};
use mdlg_core::stream::{
    member_iter, Block, Row, Schedule, StartRecord, StreamConfig, MAX_JOINTS, MAX_ROW_BITS,
};
use mdlg_wire::msg::{encode, pack_stream, Command, Fault, Message};
use mdlg_wire::FdFrame;
use proptest::prelude::*;

const START_NS: u64 = 50_000_000;

fn control(cmd: Command, at_us: u32) -> FdFrame {
    encode(&Message::Control { cmd, at_us }).unwrap()
}

/// Feeds the stream to a fresh interpreter of `joint` and returns it, started
/// at `START_NS`.
fn loaded(start: &StartRecord, rows: &[Row], joint: u8, limits: Limits) -> Interpreter<64> {
    let mut ip = Interpreter::new(Config {
        joint,
        limits,
        ..Config::default()
    });
    let mut frames = Vec::new();
    pack_stream(start, rows, |f| frames.push(f)).unwrap();
    for f in &frames {
        ip.on_frame(f, 0).unwrap();
    }
    ip.on_frame(&control(Command::Start, (START_NS / 1000) as u32), 0)
        .unwrap();
    ip.on_frame(&control(Command::End, 0), 0).unwrap();
    ip
}

fn arb_stream() -> impl Strategy<Value = (StartRecord, Vec<Row>)> {
    (
        1u8..=6,
        prop::bool::ANY,
        proptest::collection::vec(
            (
                proptest::collection::vec((20u32..400, prop::bool::ANY), 6),
                proptest::collection::vec((0usize..4, -300i64..300), 6),
            ),
            1..12,
        ),
    )
        .prop_map(|(joints, c2, rows)| {
            let cont = if c2 { Continuity::C2 } else { Continuity::C1 };
            let cfg = StreamConfig {
                joints,
                cont,
                exp: -16,
                tick_us: 1000,
                span_k: 8,
                atoms: None,
                warps: true,
                laws: false,
                pred: Default::default(),
                wide: false,
                profiles: false,
            };
            let mut p0 = [0i64; MAX_JOINTS];
            for (j, p) in p0.iter_mut().enumerate().take(usize::from(joints)) {
                *p = (j as i64 - 2) * 20_000;
            }
            // Each joint has its own spans; a row carries the joints whose
            // segments end at its start.
            let mut sched = Schedule::new(joints);
            let rows = rows
                .into_iter()
                .map(|(ticks, blocks)| {
                    let mut row = Row {
                        members: sched.members(),
                        ..Row::default()
                    };
                    // A member's span: its own, or (half the time) the
                    // previous member's, which costs one bit.
                    let mut prev = None;
                    for j in member_iter(row.members, joints) {
                        let (t, same) = ticks[j];
                        row.ticks[j] = match prev {
                            Some(p) if same => p,
                            _ => t,
                        };
                        prev = Some(row.ticks[j]);
                        let (bubbles, z) = blocks[j];
                        let n = cont.order() + 1 + bubbles.min(MAX_BUBBLES);
                        // Mild warps, −3 ..= 3 eighths (strong ones amplify the
                        // inherited velocity, 1/(1 + a), and random chains of
                        // them run off to magnitudes where the checks below
                        // measure rounding).
                        let mut b = Block {
                            n: n as u8,
                            s: 0,
                            k: 4,
                            kb: 3,
                            warp: (z.rem_euclid(7) - 3) as i8,
                            ..Block::default()
                        };
                        for i in 0..n {
                            b.z[i] = z / (i as i64 + 1);
                        }
                        row.blocks[j] = b;
                    }
                    // Rows are at most MAX_ROW_BITS long: drop bubbles of
                    // the members until it fits.
                    while row.bit_len(&cfg) > MAX_ROW_BITS {
                        let j = member_iter(row.members, joints)
                            .max_by_key(|&j| row.blocks[j].n)
                            .unwrap();
                        // Below the end-point terms a block holds (n = 0).
                        let b = &mut row.blocks[j];
                        b.n = if usize::from(b.n) > cont.order() + 1 {
                            b.n - 1
                        } else {
                            0
                        };
                        let n = usize::from(b.n);
                        b.z[n..].iter_mut().for_each(|z| *z = 0);
                    }
                    sched.advance(&row);
                    row
                })
                .collect();
            (StartRecord::at_rest(cfg, p0), rows)
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]
    /// Rows straddle frames: every frame but the last is full, the reader
    /// rebuilds exactly the rows packed, and a lost frame is refused without
    /// disturbing what was accepted (the go-back-N resend then completes it).
    #[test]
    fn continuous_packing_round_trips_and_survives_a_loss(
        (start, rows) in arb_stream(),
        lose in 0usize..8,
    ) {
        use mdlg_wire::msg::{decode, SegmentReader};
        let mut frames = Vec::new();
        pack_stream(&start, &rows, |f| frames.push(f)).unwrap();
        for f in &frames[..frames.len() - 1] {
            prop_assert_eq!(f.data().len(), 64);
        }
        fn seg(f: &FdFrame) -> mdlg_wire::msg::Segments<'_> {
            match decode(f).unwrap() {
                Message::Segments(s) => s,
                _ => unreachable!(),
            }
        }
        let mut rd = SegmentReader::new();
        let mut got = Vec::new();
        let lose = lose % frames.len();
        for (i, f) in frames.iter().enumerate() {
            if i == lose + 1 {
                // The frame after a loss is refused; nothing changes.
                let before = got.len();
                let refused = rd.read(&seg(f), |_| {}, |r| got.push(*r)).is_err();
                prop_assert!(refused);
                prop_assert_eq!(got.len(), before);
                rd.read(&seg(&frames[lose]), |_| {}, |r| got.push(*r)).unwrap();
            }
            if i != lose || i + 1 == frames.len() {
                rd.read(&seg(f), |_| {}, |r| got.push(*r)).unwrap();
            }
        }
        // `kb` is only coded for blocks with bubbles.
        let r = start.config.cont.order() + 1;
        let mut want = rows.clone();
        for row in &mut want {
            for b in &mut row.blocks {
                if usize::from(b.n) <= r {
                    b.kb = 0;
                }
            }
        }
        prop_assert_eq!(got, want);
    }

    /// Position and velocity are continuous across every hand-off (and
    /// acceleration for C2): evaluated 1 ns either side of each boundary, to
    /// the joint's single precision (`mdlg_core::poly32`: τ, the deviation
    /// from a segment's start position and the derivatives are f32, so a
    /// value 1 ns before the end carries a few f32 ulp of the position and
    /// of the deviation, which on these random chains reaches tens of
    /// radians within a segment, and τ steps by 2⁻²⁴ of the segment; at the
    /// boundary itself the position is exact).
    #[test]
    fn hand_offs_are_continuous_on_random_chains((start, rows) in arb_stream()) {
        let joints = start.config.joints;
        let mut boundaries = vec![Vec::new(); usize::from(joints)];
        let mut sched = Schedule::new(joints);
        for r in &rows {
            sched.advance(r);
            for j in member_iter(r.members, joints) {
                boundaries[j].push(sched.end(j) * 1_000_000);
            }
        }
        for j in 0..joints {
            let mut ip = loaded(&start, &rows, j, Limits::default());
            let bs = &boundaries[usize::from(j)];
            // The position the segment before the boundary starts from: its
            // deviation from it, |p − p_start|, is what its f32 evaluation
            // rounds (it can be far larger than |p|).
            let mut p_start = ip.tick(START_NS, None).reference.p;
            for (k, &b) in bs[..bs.len().saturating_sub(1)].iter().enumerate() {
                let before = ip.tick(START_NS + b - 1, None).reference;
                let after = ip.tick(START_NS + b + 1, None).reference;
                prop_assert_eq!(ip.mode(), Mode::Playing);
                // 2 ns, and τ's f32 resolution near the end of the segment
                // before the boundary (2⁻²⁴ of its duration).
                let dur_s = (b - if k == 0 { 0 } else { bs[k - 1] }) as f64 * 1e-9;
                let dt = 2e-9 + dur_s / 8_388_608.0;
                let ulp = 1.0 / 16_777_216.0 * 8.0;
                let deviation = (before.p - p_start).abs();
                prop_assert!((after.p - before.p).abs() <= (before.v.abs() + 1.0) * dt + ulp * (1.0 + before.p.abs() + deviation),
                    "joint {} position jumps at {}: {:?} -> {:?}", j, b, before, after);
                p_start = after.p;
                prop_assert!((after.v - before.v).abs() <= (before.a.abs() + after.a.abs() + 1.0) * dt + ulp * (1.0 + before.v.abs()),
                    "joint {} velocity jumps at {}: {:?} -> {:?}", j, b, before, after);
                if start.config.cont == Continuity::C2 {
                    // 2 ns of jerk (up to ~1e5 rad/s³ in these random rows)
                    // and rounding over T²: 1e-3 rad/s²; a C1 join jumps by
                    // rad/s² (see the velocity check's slack).
                    prop_assert!((after.a - before.a).abs() <= 1e-3 * (1.0 + before.a.abs()),
                        "joint {} acceleration jumps at {}: {:?} -> {:?}", j, b, before, after);
                }
            }
        }
    }
}

/// A ramp stream: joint 0 moves at 0.2 rad/s for 4 s (one row), then holds.
fn ramp_stream() -> (StartRecord, Vec<Row>) {
    let cfg = StreamConfig {
        joints: 1,
        cont: Continuity::C1,
        exp: -20,
        tick_us: 1000,
        span_k: 8,
        atoms: None,
        warps: false,
        laws: false,
        pred: Default::default(),
        wide: false,
        profiles: false,
    };
    // Hermite C1 end-point terms: position change and end velocity (scaled).
    let q = cfg.unit();
    let mut rows = Vec::new();
    let mut b = Block {
        n: 2,
        s: 0,
        k: 10,
        kb: 0,
        ..Block::default()
    };
    b.z[0] = (0.8 / q).round() as i64; // Δp over the row
    rows.push(Row {
        members: 1,
        ticks: [4000; MAX_JOINTS],
        blocks: [
            b,
            Block::default(),
            Block::default(),
            Block::default(),
            Block::default(),
            Block::default(),
            Block::default(),
            Block::default(),
        ],
        law: None,
    });
    (StartRecord::at_rest(cfg, [0; MAX_JOINTS]), rows)
}

/// A feedback model: stream time, reference → what the drive reports.
type FeedbackFn = Box<dyn Fn(f64, State) -> Feedback>;

/// Runs the ramp with feedback = reference + `fb(t)` and returns the fault.
fn run_with(limits: Limits, fb: impl Fn(f64, State) -> Feedback) -> (Fault, Mode) {
    let (start, rows) = ramp_stream();
    let mut ip = loaded(&start, &rows, 0, limits);
    for k in 0..6000u64 {
        let now = k * 1_000_000;
        let r = ip.reference();
        let t = (now as f64 - START_NS as f64) * 1e-9;
        ip.tick(now, Some(fb(t, r)));
    }
    (ip.fault(), ip.mode())
}

#[test]
fn each_predicate_fires_on_its_feedback_and_not_otherwise() {
    let limits = Limits {
        following_error: 1e-3,
        velocity: 1.0,
        torque: 100.0,
        position: (-0.5, 2.0),
    };
    let good = |_: f64, r: State| Feedback {
        position: r.p - 5e-4,
        velocity: r.v * 1.5,
        torque: 90.0,
    };
    assert_eq!(run_with(limits, good), (Fault::None, Mode::Finished));
    let cases: [(Fault, FeedbackFn); 3] = [
        (
            Fault::FollowingError,
            Box::new(|t, r| Feedback {
                position: r.p - if t > 2.0 { 2e-3 } else { 0.0 },
                velocity: r.v,
                torque: 0.0,
            }),
        ),
        (
            Fault::Velocity,
            Box::new(|t, r| Feedback {
                position: r.p,
                velocity: if t > 2.0 { 1.5 } else { r.v },
                torque: 0.0,
            }),
        ),
        (
            Fault::Torque,
            Box::new(|t, r| Feedback {
                position: r.p,
                velocity: r.v,
                torque: if t > 2.0 { -150.0 } else { 0.0 },
            }),
        ),
    ];
    for (want, fb) in cases {
        assert_eq!(run_with(limits, fb).0, want);
    }
    // Position: the ramp reaches 0.8 rad; a range ending at 0.5 stops it.
    let tight = Limits {
        position: (-0.5, 0.5),
        ..limits
    };
    assert_eq!(run_with(tight, good).0, Fault::Position);
    // NaN feedback trips a predicate instead of passing silently.
    let nan = |t: f64, r: State| Feedback {
        position: if t > 1.0 { f64::NAN } else { r.p },
        velocity: r.v,
        torque: 0.0,
    };
    assert_eq!(run_with(limits, nan).0, Fault::FollowingError);
}

/// Step and ramp responses of the IRB 4600 axis-2 drive on its estimated
/// inertia (cascaded P 10 Hz / PI 40 Hz, 1 kHz current loop, 8 kHz
/// control). Stated: rise time (10–90 %) 15–60 ms, overshoot < 25 %,
/// steady-state error < 1 % after 1 s; a 0.5 rad/s ramp with velocity
/// feed-forward, friction included: following error < 1e-4 rad after 0.3 s.
#[test]
fn drive_step_and_ramp_responses() {
    let j = 1;
    let load = IRB4600_LOAD_INERTIA[j];
    let dt = 1.25e-4;
    let run = |reference: &dyn Fn(f64) -> State, secs: f64| -> Vec<(f64, f64, f64)> {
        let mut axis = Axis::new(DriveParams::irb4600(j, load), load);
        let mut plant = RigidLoad {
            inertia: load,
            q: 0.0,
            v: 0.0,
        };
        let mut out = Vec::new();
        for k in 0..(secs / dt) as usize {
            let t = k as f64 * dt;
            let r = reference(t);
            let o = axis.control(r, plant.q, 0.0, dt);
            plant.step(&axis, o.torque, dt, 2);
            out.push((t, r.p, plant.q));
        }
        out
    };
    let h = 1e-3;
    let step = run(
        &|_| State {
            p: h,
            v: 0.0,
            a: 0.0,
        },
        1.5,
    );
    let t10 = step.iter().find(|s| s.2 >= 0.1 * h).unwrap().0;
    let t90 = step.iter().find(|s| s.2 >= 0.9 * h).unwrap().0;
    let peak = step.iter().map(|s| s.2).fold(0.0, f64::max);
    let last = step.last().unwrap().2;
    let rise = t90 - t10;
    let overshoot = (peak - h) / h;
    let sse = (last - h).abs() / h;
    eprintln!(
        "step 1 mrad: rise {:.1} ms, overshoot {:.1} %, steady-state error {:.3} %",
        rise * 1e3,
        overshoot * 100.0,
        sse * 100.0
    );
    assert!((0.015..0.060).contains(&rise), "rise {rise}");
    assert!(overshoot < 0.25, "overshoot {overshoot}");
    assert!(sse < 0.01, "steady state {sse}");
    let v = 0.5;
    let ramp = run(
        &|t| State {
            p: v * t,
            v,
            a: 0.0,
        },
        1.0,
    );
    let worst = ramp
        .iter()
        .skip((0.3 / dt) as usize)
        .map(|s| (s.1 - s.2).abs())
        .fold(0.0, f64::max);
    eprintln!(
        "ramp 0.5 rad/s: following error {:.2e} rad after 0.3 s",
        worst
    );
    assert!(worst < 1e-4, "ramp following error {worst}");
}
