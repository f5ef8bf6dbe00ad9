//! `cargo bench throughput`: every benchmark id starts with `throughput/`, so
//! the filter word and `--bench throughput` select the same set.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use mdlg_core::alphabet::{Atom, BasisFn};
use mdlg_core::{paper, read_csv_file};
use std::hint::black_box;

fn pvt5() -> mdlg_core::Trajectory {
    read_csv_file(mdlg::asset("paper/PVT5.csv")).expect("assets/paper/PVT5.csv")
}

/// The paper's generator, joint-samples per second.
fn decompose(c: &mut Criterion) {
    let traj = pvt5();
    let mut g = c.benchmark_group("throughput/decompose");
    g.throughput(Throughput::Elements((traj.len() * traj.joints()) as u64));
    g.bench_function("paper/pvt5", |b| {
        b.iter(|| paper::encode(black_box(&traj), &paper::PaperParams::default()).unwrap())
    });
    g.finish();
}

/// The joint-side evaluation `Σ αⱼ uⱼ(τ)`, evaluations per second.
fn paper_eval(c: &mut Criterion) {
    let grown: Vec<f64> = (0..519).map(|i| (i as f64 * 0.01).sin()).collect();
    let mut atoms: Vec<Atom<'_>> = BasisFn::PAPER_INITIAL
        .iter()
        .map(|&f| Atom::Analytic(f))
        .collect();
    atoms.push(Atom::Sampled(&grown));
    let alpha = [0.1, -0.2, 0.3, 0.05, -0.01, 0.02, 0.003, -0.004, 0.5];
    let mut g = c.benchmark_group("throughput/eval");
    const N: usize = 1000;
    g.throughput(Throughput::Elements(N as u64));
    g.bench_with_input(
        BenchmarkId::new("paper_merged_atom", atoms.len()),
        &atoms,
        |b, atoms| {
            b.iter(|| {
                let mut acc = 0.0;
                for k in 0..N {
                    acc += mdlg_core::alphabet::eval_merged(
                        atoms,
                        &alpha,
                        black_box(k as f64 / N as f64),
                    );
                }
                acc
            })
        },
    );
    g.finish();
}

/// The default (tolerance-guaranteed) encoder, joint-samples per second.
fn encode(c: &mut Criterion) {
    let traj = pvt5();
    let mut g = c.benchmark_group("throughput/encode");
    g.throughput(Throughput::Elements((traj.len() * traj.joints()) as u64));
    for tol in [1e-4, 6.98e-5, 1e-5] {
        g.bench_with_input(BenchmarkId::new("mdlg-c1/pvt5", tol), &tol, |b, &tol| {
            b.iter(|| {
                let p = mdlg_core::encoder::EncoderParams {
                    tol,
                    ..Default::default()
                };
                mdlg_core::encoder::encode(black_box(&traj), &p).unwrap()
            })
        });
    }
    g.bench_function("mdlg-c1-fast/pvt5/0.0001", |b| {
        b.iter(|| {
            let p = mdlg_core::encoder::EncoderParams {
                tol: 1e-4,
                effort: mdlg_core::encoder::Effort::Fast,
                ..Default::default()
            };
            mdlg_core::encoder::encode(black_box(&traj), &p).unwrap()
        })
    });
    g.finish();
    // A generated planner trajectory (6 joints, 1 ms; `mdlg gen ptp`).
    let ptp = mdlg::gen::generate(
        mdlg::gen::Kind::Ptp,
        &mdlg::gen::GenParams {
            duration: 5.0,
            ..Default::default()
        },
    );
    let mut g = c.benchmark_group("throughput/encode");
    g.sample_size(10);
    g.throughput(Throughput::Elements((ptp.len() * ptp.joints()) as u64));
    g.bench_function("mdlg-c1/ptp-5s/0.0001", |b| {
        b.iter(|| {
            let p = mdlg_core::encoder::EncoderParams {
                tol: 1e-4,
                ..Default::default()
            };
            mdlg_core::encoder::encode(black_box(&ptp), &p).unwrap()
        })
    });
    // Shared spans only, with and without warps (`OnlineEncoder` runs the
    // warped search alone).
    g.bench_function("mdlg-c1-shared/ptp-5s/0.0001", |b| {
        b.iter(|| {
            let p = mdlg_core::encoder::EncoderParams {
                tol: 1e-4,
                spans: mdlg_core::encoder::Spans::Shared,
                ..Default::default()
            };
            mdlg_core::encoder::encode(black_box(&ptp), &p).unwrap()
        })
    });
    // The fast search (`Effort::Fast`, `mdlg encode --effort fast`).
    for tol in [1e-4, 1e-5] {
        g.bench_with_input(
            BenchmarkId::new("mdlg-c1-fast/ptp-5s", tol),
            &tol,
            |b, &tol| {
                b.iter(|| {
                    let p = mdlg_core::encoder::EncoderParams {
                        tol,
                        effort: mdlg_core::encoder::Effort::Fast,
                        ..Default::default()
                    };
                    mdlg_core::encoder::encode(black_box(&ptp), &p).unwrap()
                })
            },
        );
    }
    g.finish();
}

/// The default search on one and on two threads
/// (`encoder::encode_parallel`, the same stream either way) over a 60 s
/// planner trajectory (`mdlg gen ptp --seed 7 --duration 60`): the issue's
/// two-core scaling, as a ratio of two ids measured in one run.
fn encode_threads(c: &mut Criterion) {
    let traj = mdlg::gen::generate(
        mdlg::gen::Kind::Ptp,
        &mdlg::gen::GenParams {
            duration: 60.0,
            seed: 7,
            ..Default::default()
        },
    );
    let mut g = c.benchmark_group("throughput/encode");
    g.sample_size(10);
    g.throughput(Throughput::Elements((traj.len() * traj.joints()) as u64));
    for tol in [1e-4, 1e-5] {
        for threads in [1, 2] {
            let id = format!("mdlg-c1/ptp-60s/{tol}/threads");
            g.bench_with_input(BenchmarkId::new(id, threads), &threads, |b, &threads| {
                let p = mdlg_core::encoder::EncoderParams {
                    tol,
                    ..Default::default()
                };
                b.iter(|| {
                    mdlg_core::encoder::encode_parallel(black_box(&traj), &p, threads).unwrap()
                })
            });
        }
    }
    g.finish();
}

/// The bus emulator: a master and six joints, each joint answering every
/// 64-byte segment frame with a 12-byte status; emulated frames per second.
fn bus(c: &mut Criterion) {
    use bus_sim::{Bus, BusConfig, NodeConfig};
    use mdlg_wire::FdFrame;
    const ROUNDS: u64 = 2_000;
    let mut g = c.benchmark_group("throughput/bus");
    g.throughput(Throughput::Elements(ROUNDS * 7));
    let seg = FdFrame::new(0x100, &[0x5A; 64]).unwrap();
    let status: Vec<FdFrame> = (0..6)
        .map(|j| FdFrame::new(0x200 + j, &[j as u8; 12]).unwrap())
        .collect();
    g.bench_function("fd_1_5/7_nodes", |b| {
        b.iter(|| {
            let mut bus = Bus::new(BusConfig::default());
            let master = bus.add_node(NodeConfig::new("master"));
            let joints: Vec<_> = (0..6)
                .map(|j| bus.add_node(NodeConfig::new(format!("j{j}"))))
                .collect();
            for k in 0..ROUNDS {
                let t = k * 1_000_000;
                bus.send(master, seg, t, None).unwrap();
                for (j, &n) in joints.iter().enumerate() {
                    bus.send(n, status[j], t + 10_000, None).unwrap();
                }
                bus.poll(t + 999_999);
                for &n in joints.iter().chain([&master]) {
                    while let Some(d) = bus.recv(n, t + 999_999) {
                        black_box(d);
                    }
                }
            }
            black_box(bus.metrics().frames)
        })
    });
    g.finish();
}

/// One 1 ms physics step of the IRB 4600 under gravity with joint
/// torques; steps per second (÷ 1000 = real-time factor at 1 kHz):
/// `step_1ms` the default engine (articulated-body algorithm, Runge–Kutta
/// 4), `step_1ms_rapier` Rapier's multibody with one substep.
fn arm_step(c: &mut Criterion) {
    use arm_sim::{Arm, ArmConfig, Chain, Engine};
    let chain = Chain::irb4600_40_255();
    let q0 = arm_sim::circle::START_POSE_DEG.map(f64::to_radians);
    let tau = chain.gravity_torques(&q0, 0.0);
    let mut g = c.benchmark_group("throughput/arm");
    g.throughput(Throughput::Elements(1));
    for (id, engine) in [
        ("step_1ms", Engine::Articulated),
        ("step_1ms_rapier", Engine::RAPIER),
    ] {
        let cfg = ArmConfig {
            engine,
            ..ArmConfig::default()
        };
        let mut arm = Arm::new(&chain, &q0, cfg);
        g.bench_function(id, |b| b.iter(|| black_box(arm.step(black_box(&tau)))));
    }
    g.finish();
}

/// One servo tick of the joint interpreter playing PVT5 (per joint).
fn interp_tick(c: &mut Criterion) {
    use joint_sim::{Config, Interpreter};
    let log = std::fs::read_to_string(mdlg::asset("frames/pvt5.log")).unwrap();
    let frames: Vec<(u64, mdlg_wire::FdFrame)> = log
        .lines()
        .map(|l| {
            let (t, _, f) = mdlg_wire::candump::parse_line(l).unwrap();
            (t * 1000, f)
        })
        .collect();
    let mut loaded: Interpreter<16> = Interpreter::new(Config {
        joint: 1,
        ..Config::default()
    });
    for (t, f) in &frames {
        if f.id() != mdlg_wire::msg::ID_TIME_SYNC {
            loaded.on_frame(f, *t).unwrap();
        }
    }
    // One pass over the motion: stream time 0 ..= 12.9 s at 1 kHz.
    const TICKS: u64 = 12_900;
    let mut g = c.benchmark_group("throughput/interp");
    g.throughput(Throughput::Elements(TICKS));
    g.bench_function("tick/joint", |b| {
        b.iter_batched_ref(
            || loaded.clone(),
            |ip| {
                for k in 0..TICKS {
                    black_box(ip.tick(black_box(14_000_000 + k * 1_000_000), None));
                }
            },
            criterion::BatchSize::SmallInput,
        )
    });
    g.finish();
}

criterion_group!(
    benches,
    decompose,
    paper_eval,
    encode,
    encode_threads,
    bus,
    arm_step,
    interp_tick
);
criterion_main!(benches);
