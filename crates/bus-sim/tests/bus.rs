//! The bus against hand computations: frame times, arbitration, load,
//! determinism, error confinement.

use bus_sim::{
    Babble, Bus, BusConfig, ErrorState, NodeConfig, NodeFaults, NodeId, Phy, SendError, Spike,
};
use mdlg_wire::timing::{exact_bits, worst_bits};
use mdlg_wire::FdFrame;

fn quiet(name: &str) -> NodeConfig {
    let mut c = NodeConfig::new(name);
    c.tx_delay_ns = 0;
    c.rx_delay_ns = 0;
    c
}

fn recorded(phy: Phy) -> Bus {
    Bus::new(BusConfig {
        phy,
        record: true,
        ..BusConfig::default()
    })
}

#[test]
fn frame_times_equal_the_reference_table() {
    // Identifier 0x555 with 0x55 bytes has no stuff bit at all, so its
    // length is the table's best case: 126, 259, 323, 579 bits.
    for (len, best_bits_total, us_15, us_18) in [
        (8usize, 126u64, 30.0f64 + 96.0 * 0.2, 30.0 + 96.0 * 0.125),
        (24, 259, 30.0 + 229.0 * 0.2, 30.0 + 229.0 * 0.125),
        (32, 323, 30.0 + 293.0 * 0.2, 30.0 + 293.0 * 0.125),
        (64, 579, 30.0 + 549.0 * 0.2, 30.0 + 549.0 * 0.125),
    ] {
        let f = FdFrame::new(0x555, &[0x55; 64][..len]).unwrap();
        assert_eq!(u64::from(exact_bits(&f).total()), best_bits_total);
        for (phy, us) in [(Phy::FD_1_5, us_15), (Phy::FD_1_8, us_18)] {
            let mut bus = recorded(phy);
            let a = bus.add_node(quiet("a"));
            bus.add_node(quiet("b"));
            bus.send(a, f, 0, None).unwrap();
            bus.poll(1_000_000);
            let r = bus.records()[0];
            assert_eq!(
                r.end_ns - r.start_ns,
                (us * 1000.0).round() as u64,
                "{len} B"
            );
            // And never longer than the table's worst case.
            let w = worst_bits(len).seconds(1e6, if phy == Phy::FD_1_5 { 5e6 } else { 8e6 });
            assert!(((r.end_ns - r.start_ns) as f64) < w * 1e9 + 1.0);
        }
    }
    // The worst case of the table: 8 B at 1/5 Mbit/s = 56.6 µs.
    assert!((worst_bits(8).seconds(1e6, 5e6) * 1e6 - 56.6).abs() < 1e-9);
    // Classical CAN, 8 B: at most 135 bits = 135 µs at 1 Mbit/s.
    let mut bus = recorded(Phy::CLASSIC_1M);
    let a = bus.add_node(quiet("a"));
    bus.add_node(quiet("b"));
    bus.send(a, FdFrame::new(0x555, &[0x55; 8]).unwrap(), 0, None)
        .unwrap();
    assert!(matches!(
        bus.send(a, FdFrame::new(0x555, &[0; 12]).unwrap(), 0, None),
        Err(SendError::TooLong(_))
    ));
    bus.poll(1_000_000);
    let r = bus.records()[0];
    let t = r.end_ns - r.start_ns;
    assert!(((19 + 64 + 15 + 13) * 1000..=135_000).contains(&t), "{t}");
}

#[test]
fn lowest_identifier_wins_and_delays_the_rest_by_its_frame() {
    let mut bus = recorded(Phy::FD_1_5);
    let n: Vec<NodeId> = (0..4)
        .map(|i| bus.add_node(quiet(&format!("n{i}"))))
        .collect();
    let ids = [0x300u16, 0x100, 0x200];
    for (k, &id) in ids.iter().enumerate() {
        bus.send(n[k], FdFrame::new(id, &[k as u8; 16]).unwrap(), 1000, None)
            .unwrap();
    }
    bus.poll(10_000_000);
    let r = bus.records();
    assert_eq!(
        r.iter().map(|r| r.frame.id()).collect::<Vec<_>>(),
        [0x100, 0x200, 0x300]
    );
    assert_eq!(r[0].start_ns, 1000);
    assert_eq!(r[1].start_ns, r[0].end_ns);
    assert_eq!(r[2].start_ns, r[1].end_ns);
    for w in r {
        assert_eq!(
            w.end_ns - w.start_ns,
            Phy::FD_1_5.frame_ns(&w.frame).unwrap()
        );
    }
    // Latency of the loser = winner's frame + its own (to end of frame).
    let lat = |id: u16| bus.metrics().id(id).unwrap().latencies_ns[0];
    let eof = Phy::FD_1_5.nominal_ns(3);
    assert_eq!(lat(0x200), r[1].end_ns - eof - 1000);
    assert_eq!(lat(0x200) - lat(0x100), r[1].end_ns - r[0].end_ns);
    // A frame queued while the bus is busy waits for the idle bus, then
    // beats a higher identifier queued earlier.
    let mut bus = recorded(Phy::FD_1_5);
    let a = bus.add_node(quiet("a"));
    let b = bus.add_node(quiet("b"));
    let c = bus.add_node(quiet("c"));
    bus.send(a, FdFrame::new(0x400, &[0; 64]).unwrap(), 0, None)
        .unwrap();
    bus.poll(0);
    bus.send(b, FdFrame::new(0x401, &[0; 8]).unwrap(), 10_000, None)
        .unwrap();
    bus.send(c, FdFrame::new(0x001, &[0; 8]).unwrap(), 20_000, None)
        .unwrap();
    bus.poll(1_000_000);
    let r = bus.records();
    assert_eq!(r[1].frame.id(), 0x001);
    assert_eq!(r[1].start_ns, r[0].end_ns);
}

/// Arbitration on a bus of more nodes than a 64-bit mask holds (each node
/// asked again) and on a small one: the same frames in the same order at
/// the same instants, the lowest identifier first, back to back, and every
/// other node gets each one.
#[test]
fn a_bus_of_seventy_nodes_arbitrates_as_a_small_one() {
    let run = |nodes: usize| {
        let mut bus = recorded(Phy::FD_1_5);
        let n: Vec<NodeId> = (0..nodes)
            .map(|i| {
                let mut c = quiet(&format!("n{i}"));
                c.rx_depth = 256;
                bus.add_node(c)
            })
            .collect();
        // 140 frames, identifiers in a scrambled order; on the small bus
        // each node sends several (its queue sorts them).
        for k in 0..140u16 {
            let id = (k * 37) % 140 + 1;
            let from = n[usize::from(k) % nodes];
            bus.send(from, FdFrame::new(id, &[k as u8; 8]).unwrap(), 0, None)
                .unwrap();
        }
        bus.poll(100_000_000);
        let got: Vec<(u16, u64, u64)> = bus
            .records()
            .iter()
            .map(|r| (r.frame.id(), r.start_ns, r.end_ns))
            .collect();
        let mut delivered = 0;
        for &m in &n {
            while bus.recv(m, 100_000_000).is_some() {
                delivered += 1;
            }
        }
        (got, delivered)
    };
    let (big, big_rx) = run(70);
    let (small, small_rx) = run(7);
    assert_eq!(big.len(), 140);
    assert_eq!(big, small);
    assert!(big.iter().map(|r| r.0).eq(1..=140));
    assert!(big.windows(2).all(|w| w[1].1 == w[0].2));
    assert_eq!(big_rx, 140 * 69);
    assert_eq!(small_rx, 140 * 6);
}

#[test]
fn periodic_schedule_gives_the_hand_computed_load() {
    // Six joints each send one 8-byte status frame per 1 ms, staggered by
    // 100 µs so that none waits; load = Σ frame times / 1 ms.
    let mut bus = Bus::new(BusConfig::default());
    let mut mc = NodeConfig::new("master");
    mc.rx_depth = 10_000;
    let master = bus.add_node(mc);
    let joints: Vec<NodeId> = (0..6)
        .map(|j| bus.add_node(NodeConfig::new(format!("j{j}"))))
        .collect();
    let frames: Vec<FdFrame> = (0..6)
        .map(|j| FdFrame::new(0x200 + j as u16, &[j as u8 * 37; 8]).unwrap())
        .collect();
    let per_ms: u64 = frames
        .iter()
        .map(|f| Phy::FD_1_5.frame_ns(f).unwrap())
        .sum();
    let ms = 200u64;
    for k in 0..ms {
        for (j, &node) in joints.iter().enumerate() {
            let t = k * 1_000_000 + j as u64 * 100_000;
            bus.poll(t);
            bus.send(node, frames[j], t, Some(t + 500_000)).unwrap();
        }
    }
    bus.poll(ms * 1_000_000);
    let m = bus.metrics().clone();
    let expect = 100.0 * per_ms as f64 / 1e6;
    assert!((m.mean_load_pct(ms * 1_000_000) - expect).abs() < 1e-9);
    // Every 1 ms bucket holds exactly one round; a 10 ms window likewise.
    for (k, l) in m.load_pct(10).iter().enumerate() {
        assert!((l - expect).abs() < 1e-9, "bucket {k}: {l} vs {expect}");
    }
    assert_eq!(m.frames, 6 * ms);
    assert_eq!(m.deadline_misses(), 0);
    // The master received all of them, 5 µs after each end of frame.
    let mut got = 0;
    while bus.recv(master, u64::MAX).is_some() {
        got += 1;
    }
    assert_eq!(got, 6 * ms);
    let l = m.id(0x203).unwrap().latency().unwrap();
    assert_eq!(l.min, l.max, "no queueing: every frame alike");
}

fn faulty_run(seed: u64) -> (Vec<bus_sim::Record>, bus_sim::Metrics) {
    let mut bus = Bus::new(BusConfig {
        seed,
        record: true,
        ..BusConfig::default()
    });
    let mut m = NodeConfig::new("master");
    m.faults.bit_error_rate = 2e-5;
    let master = bus.add_node(m);
    let mut joints = Vec::new();
    for j in 0..6 {
        let mut c = NodeConfig::new(format!("j{j}"));
        c.faults = NodeFaults {
            rx_loss: 0.01,
            spike: Some(Spike {
                probability: 0.02,
                extra_ns: 3_000_000,
            }),
            ..NodeFaults::default()
        };
        joints.push(bus.add_node(c));
    }
    for k in 0..300u64 {
        let t = k * 1_000_000;
        bus.poll(t);
        let f = FdFrame::new(0x100, &[(k % 251) as u8; 64]).unwrap();
        bus.send(master, f, t, Some(t + 1_000_000)).unwrap();
        for (j, &n) in joints.iter().enumerate() {
            let s = FdFrame::new(0x200 + j as u16, &[k as u8; 12]).unwrap();
            bus.send(n, s, t + 300_000, None).unwrap();
        }
        for &n in &joints {
            while bus.recv(n, t).is_some() {}
        }
    }
    bus.poll(400_000_000);
    (bus.records().to_vec(), bus.metrics().clone())
}

#[test]
fn same_seed_same_run_bit_for_bit() {
    let (r1, m1) = faulty_run(7);
    let (r2, m2) = faulty_run(7);
    assert_eq!(r1, r2);
    assert_eq!(m1, m2);
    let (r3, _) = faulty_run(8);
    assert_ne!(r1, r3, "another seed draws other faults");
    assert!(
        m1.error_frames > 0,
        "the fault rates were high enough to see"
    );
    assert!(m1.nodes[1..].iter().any(|n| n.rx_lost > 0));
}

#[test]
fn bit_errors_retransmit_and_past_the_limit_go_bus_off() {
    // A moderately noisy receiver: frames are destroyed and resent, and
    // every frame queued is received once.
    let mut bus = recorded(Phy::FD_1_5);
    let a = bus.add_node(quiet("a"));
    let mut noisy = quiet("noisy");
    noisy.faults.bit_error_rate = 2e-4;
    noisy.rx_depth = 1000;
    let b = bus.add_node(noisy);
    for k in 0..500u64 {
        bus.send(
            a,
            FdFrame::new(0x100, &[k as u8; 32]).unwrap(),
            k * 1_000_000,
            None,
        )
        .unwrap();
        bus.poll(k * 1_000_000);
    }
    bus.poll(1_000_000_000);
    let m = bus.metrics();
    assert!(m.error_frames > 10, "{}", m.error_frames);
    assert_eq!(m.id(0x100).unwrap().sent, 500);
    assert_eq!(m.id(0x100).unwrap().error_frames, m.error_frames);
    let mut got = 0;
    while bus.recv(b, u64::MAX).is_some() {
        got += 1;
    }
    assert_eq!(got, 500, "retransmission delivers everything");
    // Every destroyed attempt is followed by a retransmission of the same
    // frame, right after the error frame.
    let rec = bus.records();
    for w in rec.windows(2) {
        if !w[0].ok {
            assert_eq!(w[1].frame, w[0].frame);
            assert_eq!(w[1].start_ns, w[0].end_ns);
        }
    }

    // A transmitter whose own transceiver is broken: +8 per failed attempt,
    // −1 per success: error-passive past 127, bus-off past 255.
    let mut bus = Bus::new(BusConfig {
        auto_recover: false,
        ..BusConfig::default()
    });
    let mut bad = quiet("bad");
    bad.faults.bit_error_rate = 0.05;
    let s = bus.add_node(bad);
    let r = bus.add_node(quiet("r"));
    bus.add_node(quiet("third"));
    let mut states = Vec::new();
    for k in 0..40u64 {
        let t = k * 1_000_000;
        let _ = bus.send(s, FdFrame::new(0x123, &[0; 64]).unwrap(), t, None);
        bus.poll(t);
        states.push(bus.error_state(s).unwrap());
    }
    assert!(states.iter().any(|s| s.0 == ErrorState::Passive));
    assert_eq!(bus.error_state(s).unwrap().0, ErrorState::BusOff);
    assert_eq!(bus.metrics().nodes[0].bus_off, 1);
    // A bus-off node sends nothing; the others go on.
    let before = bus.metrics().frames;
    bus.send(r, FdFrame::new(0x050, &[1; 8]).unwrap(), 50_000_000, None)
        .unwrap();
    bus.poll(60_000_000);
    assert_eq!(bus.metrics().frames, before + 1);
    assert_eq!(bus.metrics().nodes[0].tx_ok, 0);
    bus.recover(s);
    assert_eq!(bus.error_state(s).unwrap(), (ErrorState::Active, 0, 0));
}

#[test]
fn forced_bus_off_recovers_after_128_times_11_bits() {
    let mut bus = recorded(Phy::FD_1_5);
    let mut c = quiet("j");
    c.faults.bus_off_at = vec![5_000_000];
    let j = bus.add_node(c);
    let m = bus.add_node(quiet("m"));
    bus.send(j, FdFrame::new(0x201, &[0; 12]).unwrap(), 5_000_000, None)
        .unwrap();
    bus.poll(5_000_000);
    assert_eq!(bus.error_state(j).unwrap().0, ErrorState::BusOff);
    bus.poll(20_000_000);
    let r = bus.records();
    assert_eq!(r.len(), 1);
    assert_eq!(r[0].start_ns, 5_000_000 + 128 * 11 * 1000);
    assert!(bus.recv(m, u64::MAX).is_some());
}

#[test]
fn lone_node_stops_counting_at_error_passive() {
    // No receiver acknowledges: ACK errors push the counter to 128, and the
    // error-passive rule keeps it there: a lone node never goes bus-off.
    let mut bus = Bus::new(BusConfig::default());
    let a = bus.add_node(quiet("alone"));
    bus.send(a, FdFrame::new(0x10, &[0; 8]).unwrap(), 0, None)
        .unwrap();
    bus.poll(100_000_000);
    let (st, tec, _) = bus.error_state(a).unwrap();
    assert_eq!(st, ErrorState::Passive);
    assert_eq!(tec, 128);
    assert_eq!(bus.queued(a), 1, "the frame is kept for a receiver");
}

#[test]
fn full_queue_refuses_and_hands_the_frame_back() {
    let mut bus = Bus::new(BusConfig::default());
    let mut c = quiet("a");
    c.tx_depth = 3;
    let a = bus.add_node(c);
    bus.add_node(quiet("b"));
    let f = FdFrame::new(0x100, &[9; 8]).unwrap();
    for _ in 0..3 {
        bus.send(a, f, 0, None).unwrap();
    }
    assert_eq!(bus.send(a, f, 0, None), Err(SendError::QueueFull(f)));
    assert_eq!(bus.metrics().nodes[0].refused, 1);
    assert_eq!(bus.metrics().id(0x100).unwrap().refused, 1);
    bus.poll(10);
    assert_eq!(
        bus.send(a, f, 5, None),
        Err(SendError::TimeWentBack {
            now_ns: 5,
            bus_ns: 10
        })
    );
}

#[test]
fn babbler_starves_lower_priorities_and_offline_node_misses_frames() {
    let mut bus = recorded(Phy::FD_1_5);
    let m = bus.add_node(quiet("m"));
    let mut bab = quiet("babbler");
    bab.faults.babble = Some(Babble {
        id: 0x001,
        len: 8,
        from_ns: 1_000_000,
        until_ns: 6_000_000,
    });
    bus.add_node(bab);
    let mut off = quiet("off");
    off.faults.offline = vec![(20_000_000, 30_000_000)];
    let o = bus.add_node(off);
    bus.send(
        m,
        FdFrame::new(0x100, &[0; 8]).unwrap(),
        2_000_000,
        Some(3_000_000),
    )
    .unwrap();
    bus.poll(10_000_000);
    let lat = bus.metrics().id(0x100).unwrap().latencies_ns[0];
    assert!(lat > 4_000_000, "waited out the babbler: {lat}");
    assert_eq!(bus.metrics().deadline_misses(), 1);
    assert!(bus.metrics().nodes[1].babble > 50);
    while bus.recv(o, u64::MAX).is_some() {}
    bus.send(m, FdFrame::new(0x100, &[1; 8]).unwrap(), 25_000_000, None)
        .unwrap();
    bus.send(m, FdFrame::new(0x100, &[2; 8]).unwrap(), 35_000_000, None)
        .unwrap();
    bus.poll(40_000_000);
    let d = bus.recv(o, u64::MAX).unwrap();
    assert_eq!(
        d.frame.data()[0],
        2,
        "the frame sent while offline is not seen"
    );
    assert!(bus.recv(o, u64::MAX).is_none());
}

#[test]
fn spikes_delay_deliveries() {
    let mut bus = Bus::new(BusConfig::default());
    let a = bus.add_node(quiet("a"));
    let mut c = quiet("b");
    c.faults.spike = Some(Spike {
        probability: 1.0,
        extra_ns: 4_000_000,
    });
    let b = bus.add_node(c);
    bus.send(a, FdFrame::new(0x100, &[0; 8]).unwrap(), 0, None)
        .unwrap();
    bus.poll(1_000_000);
    assert!(bus.recv(b, 1_000_000).is_none());
    let d = bus.recv(b, 5_000_000).unwrap();
    assert!(d.at_ns > 4_000_000 && d.at_ns < 4_100_000);
}

#[test]
fn candump_and_mcap_outputs() {
    let mut bus = recorded(Phy::FD_1_5);
    let a = bus.add_node(quiet("a"));
    bus.add_node(quiet("b"));
    bus.send(a, FdFrame::new(0x123, &[0xAB, 0xCD]).unwrap(), 0, None)
        .unwrap();
    bus.poll(1_000_000);
    let mut log = Vec::new();
    bus_sim::record::write_candump(&bus, "can0", &mut log).unwrap();
    let text = String::from_utf8(log).unwrap();
    let line = text.lines().next().unwrap();
    let (t, iface, f) = mdlg_wire::candump::parse_line(line).unwrap();
    assert_eq!(
        (iface, f.id(), f.data()),
        ("can0", 0x123, &[0xAB, 0xCD][..])
    );
    assert_eq!(t, bus.records()[0].end_ns / 1000);
    let mut buf = std::io::Cursor::new(Vec::new());
    {
        let mut w = mcap::Writer::new(&mut buf).unwrap();
        bus_sim::record::write_mcap(&bus, 10, "", 0, &mut w).unwrap();
        w.finish().unwrap();
    }
    let bytes = buf.into_inner();
    let msgs: Vec<_> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    let frames = msgs
        .iter()
        .filter(|m| m.channel.topic == "/bus/frames")
        .count();
    assert_eq!(frames, 1);
    assert!(msgs.iter().any(|m| m.channel.topic == "/bus/load"));
}
