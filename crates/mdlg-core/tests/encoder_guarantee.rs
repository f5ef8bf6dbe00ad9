//! The default encoder's guarantee, checked on what a joint rebuilds from the
//! bits: write the stream, read it back, decode, compare with the input.

use mdlg_core::bits::{BitReader, BitWriter};
use mdlg_core::encoder::{encode, Effort, EncoderParams, OnlineEncoder, Spans};
use mdlg_core::poly::{Continuity, Segment, State};
use mdlg_core::stream::{
    member_iter, JointDecoder, Row, Schedule, StartRecord, StreamDecoder, MAX_JOINTS,
};
use mdlg_core::Trajectory;
use proptest::prelude::*;

/// Serialises the encoding to bits, parses it back, and plays it at `times`.
fn rebuild_from_bits(enc: &mdlg_core::encoder::Encoded, times: &[f64]) -> Vec<Vec<f64>> {
    let mut buf = vec![0u8; (enc.bits() as usize).div_ceil(8) + 8];
    let mut w = BitWriter::new(&mut buf);
    enc.start.write(&mut w).unwrap();
    for r in &enc.rows {
        r.write(&enc.start.config, &mut w).unwrap();
    }
    assert_eq!(
        w.position() as u64,
        enc.bits(),
        "bit_len must match what is written"
    );
    let mut rd = BitReader::new(&buf);
    let start = StartRecord::read(&mut rd).unwrap();
    assert_eq!(start, enc.start);
    let mut sched = Schedule::new(start.config.joints);
    let rows: Vec<Row> = (0..enc.rows.len())
        .map(|_| {
            let r = Row::read(&start.config, sched.members(), &mut rd).unwrap();
            sched.advance(&r);
            r
        })
        .collect();
    for (i, (a, b)) in rows.iter().zip(&enc.rows).enumerate() {
        for j in 0..MAX_JOINTS {
            assert_eq!(a.blocks[j], b.blocks[j], "row {i} joint {j} block");
            assert_eq!(a.ticks[j], b.ticks[j], "row {i} joint {j} ticks");
        }
        assert_eq!(a, b, "row {i}");
    }
    assert_eq!(rows, enc.rows);
    let n = usize::from(start.config.joints);
    let mut dec = StreamDecoder::new(enc.t0);
    dec.start(&start);
    // Each joint's chain of segments, played independently.
    let mut chains = vec![Vec::new(); n];
    let mut segs = [Segment::hold(0.0, 1.0, State::default(), start.config.cont); MAX_JOINTS];
    for r in &rows {
        let m = dec.row(r, &mut segs).unwrap();
        for j in member_iter(m, start.config.joints) {
            chains[j].push(segs[j]);
        }
    }
    // A joint's own decoder builds the same segments, bit for bit.
    for (j, chain) in chains.iter().enumerate() {
        let mut jd = JointDecoder::new(j as u8, enc.t0);
        jd.start(&start).unwrap();
        let own: Vec<Segment> = rows
            .iter()
            .filter_map(|r| jd.row(r, None).unwrap())
            .collect();
        assert_eq!(
            &own, chain,
            "joint {j}: JointDecoder differs from StreamDecoder"
        );
    }
    let mut out = vec![Vec::new(); n];
    for j in 0..n {
        let c = &chains[j];
        let mut i = 0;
        for &t in times {
            while i + 1 < c.len() && t > c[i].t0 + c[i].dur + 1e-9 {
                i += 1;
            }
            out[j].push(c[i].eval(t).p);
        }
    }
    out
}

fn max_err(traj: &Trajectory, r: &[Vec<f64>]) -> f64 {
    (0..traj.joints())
        .flat_map(|j| traj.joint(j).iter().zip(&r[j]).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max)
}

/// A planner-like move: smooth rest-to-rest segments with a random switch.
fn planner_like(seed: &[f64], joints: usize, n: usize, dt: f64) -> Trajectory {
    let t: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
    let dur = t[n - 1];
    let q = (0..joints)
        .map(|j| {
            let amp = seed[j % seed.len()];
            let sw = 0.3 + 0.4 * seed[(j + 1) % seed.len()].abs();
            t.iter()
                .map(|&tt| {
                    let x = tt / dur;
                    let s = x * x * x * (10.0 - 15.0 * x + 6.0 * x * x);
                    amp * s + 0.05 * amp * ((x - sw).max(0.0)).powi(2) + 0.01 * (7.0 * tt).sin()
                })
                .collect()
        })
        .collect();
    Trajectory::new(t, q).unwrap()
}

/// All eight of the paper's circles (25 ms, jittered sample times), every
/// continuity, both span searches: the bound holds through the bits and no
/// input is refused (samples a few µs after a knot once made the next
/// segment unencodable).
#[test]
fn paper_data_meets_tol_through_the_bits() {
    for i in 1..=8 {
        let traj = mdlg_core::read_csv_file(format!(
            "{}/../../assets/paper/PVT{i}.csv",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap();
        for cont in [Continuity::C0, Continuity::C1, Continuity::C2] {
            for (tol, spans, effort) in [
                (1e-4, Spans::Shared, Effort::Best),
                (0.004f64.to_radians(), Spans::Best, Effort::Best),
                (1e-5, Spans::PerJoint, Effort::Best),
                (1e-4, Spans::Best, Effort::Fast),
                (1e-5, Spans::Best, Effort::Fast),
            ] {
                let enc = encode(
                    &traj,
                    &EncoderParams {
                        tol,
                        continuity: cont,
                        spans,
                        effort,
                        ..Default::default()
                    },
                )
                .unwrap_or_else(|e| panic!("PVT{i} {cont:?} {tol:e} {spans:?} {effort:?}: {e}"));
                let r = rebuild_from_bits(&enc, traj.times());
                let e = max_err(&traj, &r);
                assert!(
                    e <= tol,
                    "PVT{i} {cont:?} {spans:?}: max error {e:e} > tol {tol:e}"
                );
            }
        }
    }
}

#[test]
fn joins_are_continuous_to_the_requested_order() {
    let traj = planner_like(&[0.8, -0.4, 1.2], 3, 2000, 0.001);
    for cont in [Continuity::C1, Continuity::C2] {
        let enc = encode(
            &traj,
            &EncoderParams {
                tol: 1e-5,
                continuity: cont,
                ..Default::default()
            },
        )
        .unwrap();
        assert_continuous(&enc, cont);
    }
}

/// Consecutive segments of every joint meet without a gap, with equal
/// positions and velocities (and accelerations under C2): positions
/// exactly, the derivatives to the joint's single precision (a few f32
/// ulp: `mdlg_core::poly32`).
fn assert_continuous(enc: &mdlg_core::encoder::Encoded, cont: Continuity) {
    let mut dec = StreamDecoder::new(enc.t0);
    dec.start(&enc.start);
    let mut prev: [Option<Segment>; MAX_JOINTS] = [None; MAX_JOINTS];
    let mut cur = [Segment::hold(0.0, 1.0, State::default(), cont); MAX_JOINTS];
    for (i, r) in enc.rows.iter().enumerate() {
        let m = dec.row(r, &mut cur).unwrap();
        for j in member_iter(m, enc.start.config.joints) {
            if let Some(p) = prev[j] {
                let (a, b) = (p.eval(p.t0 + p.dur), cur[j].eval(cur[j].t0));
                assert!(
                    (p.t0 + p.dur - cur[j].t0).abs() < 1e-9,
                    "joint {j}: gap at row {i}"
                );
                assert_eq!(a.p, b.p, "position jumps at row {i}");
                assert!(
                    (a.v - b.v).abs() <= 2e-6 * (1.0 + a.v.abs()),
                    "velocity jumps at row {i}"
                );
                if cont == Continuity::C2 {
                    assert!(
                        (a.a - b.a).abs() <= 2e-5 * (1.0 + a.a.abs()),
                        "acceleration jumps at row {i}"
                    );
                }
            }
            prev[j] = Some(cur[j]);
        }
    }
}

/// Joints that follow one smooth path under a trapezoidal time law (ramp,
/// cruise, brake), sampled from shortly after the move began until shortly
/// before it ends: the encoder finds the shared law, the stream carries it
/// in a row (after a short lead-in row off rest), the bound holds through
/// the bits, joins stay C1, and the stream is far shorter than without
/// laws. Several laws and sample rates, none of them the paper's.
#[test]
fn a_shared_trapezoidal_time_law_is_found_and_keeps_the_bound() {
    for (ta, tc, dt, lead) in [
        (1.2, 3.0, 0.01, 0.03),
        (0.8, 1.5, 0.004, 0.0),
        (2.0, 1.0, 0.02, 0.05),
    ] {
        let total = 2.0 * ta + tc;
        // Path parameter s(t) ∈ [0, 1], speed v = 1 / (ta + tc).
        let v = 1.0 / (ta + tc);
        let s = |t: f64| {
            let t = t.clamp(0.0, total);
            if t < ta {
                0.5 * v / ta * t * t
            } else if t < ta + tc {
                0.5 * v * ta + v * (t - ta)
            } else {
                let w = total - t;
                1.0 - 0.5 * v / ta * w * w
            }
        };
        let n = ((total - 2.0 * lead) / dt) as usize;
        let times: Vec<f64> = (0..=n).map(|k| k as f64 * dt).collect();
        let shape = |j: usize, x: f64| {
            let f = j as f64;
            0.6 * (1.0 + 0.3 * f) * (2.1 * x + 0.4 * f).sin() + 0.2 * x * x - 0.1 * f * x
        };
        let q: Vec<Vec<f64>> = (0..4)
            .map(|j| times.iter().map(|&t| shape(j, s(t + lead))).collect())
            .collect();
        let traj = Trajectory::new(times, q).unwrap();
        let tol = 1e-4;
        let p = EncoderParams {
            tol,
            ..Default::default()
        };
        let enc = encode(&traj, &p).unwrap();
        assert!(
            enc.rows.iter().any(|r| r.law.is_some()),
            "ta {ta}: no law row in {} rows",
            enc.rows.len()
        );
        assert!(enc.start.config.laws);
        let e = max_err(&traj, &rebuild_from_bits(&enc, traj.times()));
        assert!(e <= tol, "ta {ta}: max error {e:e} > tol");
        assert_continuous(&enc, Continuity::C1);
        let plain = encode(&traj, &EncoderParams { laws: false, ..p }).unwrap();
        assert!(!plain.start.config.laws);
        assert!(
            enc.bits() * 4 < plain.bits() * 3,
            "ta {ta}: {} bits with laws, {} without",
            enc.bits(),
            plain.bits()
        );
    }
}

/// A joint that moves as a constant minus two others (a wrist that keeps
/// the tool's orientation) is declared predicted, its blocks are mostly
/// residuals, the bound holds through the bits, and the stream is shorter
/// than without prediction.
#[test]
fn a_dependent_joint_is_predicted_and_keeps_the_bound() {
    let base = planner_like(&[0.8, -0.4, 1.2, 0.3], 4, 3000, 0.001);
    let mut q: Vec<Vec<f64>> = base.columns().to_vec();
    let dep: Vec<f64> = (0..base.len()).map(|k| 1.5 - q[1][k] - q[2][k]).collect();
    q.insert(3, dep);
    let traj = Trajectory::new(base.times().to_vec(), q).unwrap();
    let tol = 1e-5;
    let p = EncoderParams {
        tol,
        spans: Spans::Shared,
        // Row-length limits as for planner output (this one has neither
        // rests nor switch points, so `encode` would lift them).
        smooth_segments: false,
        ..Default::default()
    };
    let enc = encode(&traj, &p).unwrap();
    let pred = enc.start.config.pred;
    assert_eq!((pred.plus[3], pred.minus[3]), (0, 0b110));
    let predicted = enc.rows.iter().filter(|r| r.blocks[3].pred).count();
    // At least half: the first row (every joint leaving its start state)
    // and the last may go without.
    assert!(
        predicted * 2 >= enc.rows.len() && predicted >= 2,
        "{predicted} of {} rows",
        enc.rows.len()
    );
    let e = max_err(&traj, &rebuild_from_bits(&enc, traj.times()));
    assert!(e <= tol, "max error {e:e}");
    assert_continuous(&enc, Continuity::C1);
    let plain = encode(
        &traj,
        &EncoderParams {
            predict: false,
            ..p
        },
    )
    .unwrap();
    assert!(!plain.start.config.pred.any());
    assert!(
        enc.bits() < plain.bits(),
        "{} vs {} bits",
        enc.bits(),
        plain.bits()
    );
}

#[test]
fn online_encoder_emits_the_offline_rows_with_bounded_delay() {
    let traj = planner_like(&[0.5, 0.9], 2, 3000, 0.001);
    let online = |p: EncoderParams| {
        let mut on = OnlineEncoder::new(2, p);
        let mut rows = Vec::new();
        let mut emitted_at = Vec::new();
        for k in 0..traj.len() {
            let before = rows.len();
            on.push(
                traj.times()[k],
                &[traj.joint(0)[k], traj.joint(1)[k]],
                &mut rows,
            )
            .unwrap();
            for _ in before..rows.len() {
                emitted_at.push(k);
            }
        }
        let all = on.finish(&mut rows).unwrap();
        assert_eq!(all.rows, rows);
        (all, emitted_at)
    };
    let best = EncoderParams {
        tol: 1e-5,
        max_ticks: 400,
        // The online encoder cannot judge a whole trajectory's smoothness;
        // `encode` judges it only with this on.
        smooth_segments: false,
        ..Default::default()
    };
    // With a fixed span choice and no warps `encode` runs once and the rows
    // must be identical; with `Spans::Best` it also tries per-joint spans,
    // and with warps streams with and without them, and keeps the smallest,
    // which the online encoder can only match or exceed.
    assert!(online(best).0.bits() >= encode(&traj, &best).unwrap().bits());
    let fast = EncoderParams {
        effort: Effort::Fast,
        ..best
    };
    let best = EncoderParams {
        warps: false,
        laws: false,
        ..best
    };
    // Warps on, spans fixed: the online stream is the warped one.
    let warped = EncoderParams {
        spans: Spans::Shared,
        warps: true,
        laws: false,
        ..best
    };
    let (on_w, _) = online(warped);
    assert!(on_w.start.config.warps);
    assert!(on_w.bits() >= encode(&traj, &warped).unwrap().bits());
    for (spans, p) in [
        (
            Spans::Shared,
            EncoderParams {
                spans: Spans::Shared,
                ..best
            },
        ),
        (
            Spans::PerJoint,
            EncoderParams {
                spans: Spans::PerJoint,
                ..best
            },
        ),
        // The fast search keeps state from row to row (the previous span):
        // online it must make the same choices.
        (Spans::Best, fast),
    ] {
        let offline = encode(&traj, &p).unwrap();
        let (all, emitted_at) = online(p);
        assert_eq!(all.rows, offline.rows, "{spans:?}");
        // Delay: a row is out within max_ticks samples of its start.
        let mut sched = Schedule::new(offline.start.config.joints);
        for (r, &k) in offline.rows.iter().zip(&emitted_at) {
            let start = sched.start() as usize;
            assert!(
                k <= start + 400 + 1,
                "{spans:?}: row starting at {start} emitted at sample {k}"
            );
            sched.advance(r);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]
    #[test]
    fn random_trajectories_meet_tol_after_quantisation(
        seed in prop::collection::vec(-2.0f64..2.0, 3),
        tol_exp in 3.0f64..6.0,
        noise in 0.0f64..1.0,
        cont in 0u8..3,
        jitter in 0.0f64..0.1,
        fast in any::<bool>(),
    ) {
        let tol = 10f64.powf(-tol_exp);
        let base = planner_like(&seed, 3, 1500, 0.001);
        // Sample times jittered by up to ±jitter·Δt (a controller's clock),
        // so that samples fall just after knots as well as on them.
        let times: Vec<f64> = base.times().iter().enumerate()
            .map(|(k, &t)| t + jitter * 1e-3 * ((((k * 2654435761) % 1000) as f64) / 500.0 - 1.0))
            .collect();
        // Add sensor-like noise of up to 2·tol: the guarantee must still hold.
        let q: Vec<Vec<f64>> = (0..3).map(|j| base.joint(j).iter().enumerate()
            .map(|(k, v)| v + noise * 2.0 * tol * (((k * 7919 + j * 104729) % 1000) as f64 / 500.0 - 1.0)).collect()).collect();
        let traj = Trajectory::new(times, q).unwrap();
        let effort = if fast { Effort::Fast } else { Effort::Best };
        let p = EncoderParams { tol, continuity: Continuity::from_order(cont).unwrap(), effort, ..Default::default() };
        let enc = encode(&traj, &p).unwrap();
        let r = rebuild_from_bits(&enc, traj.times());
        let e = max_err(&traj, &r);
        prop_assert!(e <= tol, "{effort:?}: max error {e:e} > tol {tol:e}");
    }
}

/// Motion far beyond anything an arm does (100 rad at 8 rad/s, and a signal
/// alternating by megaradians every sample): the encoder either meets tol on
/// the rebuilt signal or returns an error; it never hands out a stream that
/// misses tol (a run of one-tick C1 rows once diverged here and the rows
/// that could not be coded were replaced by extrapolation).
#[test]
fn extreme_input_meets_tol_or_is_an_error() {
    let t: Vec<f64> = (0..2000).map(|k| k as f64 * 1e-3).collect();
    let fast = Trajectory::new(
        t.clone(),
        vec![
            t.iter().map(|x| 100.0 * (8.0 * x).sin()).collect(),
            t.iter().map(|x| 100.0 * (3.0 * x).sin()).collect(),
        ],
    )
    .unwrap();
    let wild = Trajectory::new(
        t.clone(),
        vec![(0..t.len())
            .map(|k| if k % 2 == 0 { 4e6 } else { -4e6 } * (k as f64 / 2000.0))
            .collect()],
    )
    .unwrap();
    for (name, traj) in [("fast", &fast), ("wild", &wild)] {
        for (tol, effort) in [
            (1e-4, Effort::Best),
            (1e-5, Effort::Best),
            (1e-4, Effort::Fast),
            (1e-5, Effort::Fast),
        ] {
            let p = EncoderParams {
                tol,
                effort,
                ..Default::default()
            };
            match encode(traj, &p) {
                Ok(enc) => {
                    let rec = rebuild_from_bits(&enc, traj.times());
                    for j in 0..traj.joints() {
                        for (a, b) in traj.joint(j).iter().zip(&rec[j]) {
                            assert!((a - b).abs() <= tol, "{name} at {tol}: {a} vs {b}");
                        }
                    }
                }
                Err(e) => assert!(
                    matches!(
                        e,
                        mdlg_core::encoder::EncodeError::Unencodable { .. }
                            | mdlg_core::encoder::EncodeError::PositionRange { .. }
                    ),
                    "{name}: {e}"
                ),
            }
        }
    }
    // The fast sine is encodable.
    assert!(encode(
        &fast,
        &EncoderParams {
            tol: 1e-5,
            ..Default::default()
        }
    )
    .is_ok());
}

/// The full search on several threads gives the one-thread stream, bit for
/// bit: every variant (span search × warps, and the law-less rerun), each
/// deterministic, and the same pick; and a jerk-profile stream, its joints
/// coded on the threads, sent alone where it takes under
/// [`mdlg_core::encoder::DECISIVE`] of the fast search's bits.
#[test]
fn threads_give_the_one_thread_stream_bit_for_bit() {
    use mdlg_core::encoder::encode_parallel;
    let planner = planner_like(&[0.9, -0.5, 1.1, 0.2, -0.7, 0.4], 6, 4000, 0.001);
    let s_curve = s_curves(3, 3, 2500);
    for (tr, tol) in [
        (&planner, 1e-4),
        (&planner, 1e-5),
        (&s_curve, 1e-4),
        (&s_curve, 1e-5),
    ] {
        let p = EncoderParams {
            tol,
            ..Default::default()
        };
        let one = encode(tr, &p).unwrap();
        for threads in [2, 3, 8] {
            let many = encode_parallel(tr, &p, threads).unwrap();
            assert_eq!(many.start, one.start, "{threads} threads at {tol}");
            assert_eq!(many.rows, one.rows, "{threads} threads at {tol}");
            assert_eq!(many.bits(), one.bits());
        }
    }
}

/// Jerk-limited S-curve moves with switches between samples (seven phases
/// of ±J or 0 per move, rests between moves): every joint exactly piecewise
/// cubic with one jerk magnitude.
fn s_curves(seed: u64, joints: usize, n: usize) -> Trajectory {
    let mut x = seed | 1;
    let mut rnd = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        (x >> 11) as f64 / (1u64 << 53) as f64
    };
    let dt = 1e-3;
    let mut q = Vec::with_capacity(joints);
    for _ in 0..joints {
        let jerk = 40.0 + 40.0 * rnd();
        // Phases (start [s], jerk), moves of random sign and shape.
        let mut phases = vec![(0.0, 0.0)];
        let mut t = 0.05 + 0.1 * rnd();
        while t < n as f64 * dt {
            let (tj, ta, tv) = (0.03 + 0.1 * rnd(), 0.2 * rnd(), 0.3 * rnd());
            let s = if rnd() < 0.5 { 1.0 } else { -1.0 };
            for (d, j) in [
                (tj, s),
                (ta, 0.0),
                (tj, -s),
                (tv, 0.0),
                (tj, -s),
                (ta, 0.0),
                (tj, s),
            ] {
                phases.push((t, j * jerk));
                t += d;
            }
            phases.push((t, 0.0));
            t += 0.1 + 0.3 * rnd();
        }
        let p0 = 2.0 * (rnd() - 0.5);
        let (mut p, mut v, mut a) = (p0, 0.0, 0.0);
        let mut col = Vec::with_capacity(n);
        let mut i = 0;
        let mut at = 0.0;
        for k in 0..n {
            let tk = k as f64 * dt;
            while i + 1 < phases.len() && phases[i + 1].0 <= tk {
                let (d, j) = (phases[i + 1].0 - at, phases[i].1);
                p += d * (v + d * (a / 2.0 + d * j / 6.0));
                v += d * (a + d * j / 2.0);
                a += d * j;
                at = phases[i + 1].0;
                i += 1;
            }
            let (d, j) = (tk - at, phases[i].1);
            col.push(p + d * (v + d * (a / 2.0 + d * j / 6.0)));
        }
        q.push(col);
    }
    let t = (0..n).map(|k| k as f64 * dt).collect();
    Trajectory::new(t, q).unwrap()
}

/// The default encoder codes S-curves as jerk profiles at 1e-5 rad: the
/// stream says so, every sample rebuilt from the bits (both decoders) is
/// within tol, the joins are C2, and the stream is at most 0.7 of the
/// best polynomial stream's bits (about two thirds here). At 1e-4 the polynomials may be
/// shorter; the shorter stream is kept.
#[test]
fn s_curves_are_coded_as_jerk_profiles_within_tol() {
    for (seed, tol) in [(3u64, 1e-4), (3, 1e-5), (5, 1e-5)] {
        let traj = s_curves(seed, 3, 2500);
        let p = EncoderParams {
            tol,
            ..Default::default()
        };
        let enc = encode(&traj, &p).unwrap();
        let r = rebuild_from_bits(&enc, traj.times());
        let e = max_err(&traj, &r);
        assert!(e <= tol, "seed {seed}: {e:e} > {tol:e}");
        let poly = encode(
            &traj,
            &EncoderParams {
                jerk_profiles: false,
                ..p
            },
        )
        .unwrap();
        assert!(!poly.start.config.profiles);
        assert!(enc.bits() <= poly.bits());
        if tol > 1e-5 {
            continue;
        }
        assert!(enc.start.config.profiles, "seed {seed}: no profile stream");
        assert_eq!(enc.start.config.cont, Continuity::C2);
        assert_continuous(&enc, Continuity::C2);
        assert!(
            10 * enc.bits() <= 7 * poly.bits(),
            "seed {seed}: profiles {} bits, polynomials {}",
            enc.bits(),
            poly.bits()
        );
    }
}

/// A sampled S-curve that does not start at rest, or whose samples are
/// rounded far above the jerk's third differences, is no profile: the
/// encoder keeps its polynomial stream, within tol.
#[test]
fn what_is_not_a_jerk_profile_keeps_the_polynomial_stream() {
    let traj = s_curves(7, 2, 1500);
    // Rounded to 1e-7 rad: third differences drown in the rounding.
    let q: Vec<Vec<f64>> = (0..2)
        .map(|j| {
            traj.joint(j)
                .iter()
                .map(|v| (v * 1e7).round() / 1e7)
                .collect()
        })
        .collect();
    let rounded = Trajectory::new(traj.times().to_vec(), q).unwrap();
    let p = EncoderParams {
        tol: 1e-5,
        ..Default::default()
    };
    let enc = encode(&rounded, &p).unwrap();
    assert!(!enc.start.config.profiles);
    let r = rebuild_from_bits(&enc, rounded.times());
    assert!(max_err(&rounded, &r) <= 1e-5);
}
