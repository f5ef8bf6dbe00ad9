//! Round trips and refusals of the stream records.

use super::block::{warp_code, warp_from_code};
use super::law::{read_law, LAW_SPEED_K};
use super::*;
use crate::bits::{BitReader, BitWriter};
use crate::poly::{Continuity, Law, Segment, State, MAX_COEFS};

fn cfg(joints: u8) -> StreamConfig {
    StreamConfig {
        joints,
        cont: Continuity::C1,
        exp: -16,
        tick_us: 1000,
        span_k: 8,
        atoms: None,
        warps: false,
        laws: false,
        pred: Predictors::default(),
        wide: false,
        profiles: false,
    }
}

/// Every warp round-trips through its 4-bit code; a stream without
/// warps spends no bit on them, one with warps one bit per block with
/// coefficients plus four for a warp; the decoder builds the warped
/// segment.
#[test]
fn warps_round_trip_and_cost_what_bit_len_says() {
    for k in -MAX_WARP..=MAX_WARP {
        if k != 0 {
            assert_eq!(warp_from_code(warp_code(k)), Some(k));
        }
    }
    let plain = cfg(1);
    let warped = StreamConfig {
        warps: true,
        ..plain
    };
    let mut b = Block {
        n: 4,
        s: 0,
        k: 3,
        kb: 1,
        warp: -8,
        ..Block::default()
    };
    b.z[..4].copy_from_slice(&[9, -4, 2, 1]);
    let unwarped = Block { warp: 0, ..b };
    assert_eq!(b.bit_len(&warped), unwarped.bit_len(&plain) + 5);
    assert_eq!(unwarped.bit_len(&warped), unwarped.bit_len(&plain) + 1);
    for blk in [b, unwarped, Block { warp: 8, ..b }, Block { warp: 3, ..b }] {
        let mut buf = [0u8; 32];
        let mut w = BitWriter::new(&mut buf);
        blk.write(&warped, false, &mut w).unwrap();
        let bits = w.position();
        assert_eq!(bits as u32, blk.bit_len(&warped));
        let mut rd = BitReader::with_bits(&buf, bits);
        assert_eq!(Block::read(&warped, false, &mut rd).unwrap(), blk);
        let seg = block_segment(&warped, &blk, None, None, (0.0, 1.0), State::default());
        assert_eq!(seg.warp, f64::from(blk.warp) / 8.0);
    }
    // In a stream without warps a block's warp is not coded (and not applied).
    let seg = block_segment(&plain, &b, None, None, (0.0, 1.0), State::default());
    assert_eq!(seg.warp, 0.0);
}

/// In a wide stream a block with bubbles codes a 4-bit order and a 2-bit
/// decay (three bits more than a narrow one), every order and decay
/// round-trips, and the orders fall as `decay_shift` says; a check that
/// skips the coefficients lands where a full read does.
#[test]
fn wide_blocks_round_trip_with_their_orders_and_decay() {
    let narrow = cfg(1);
    let wide = StreamConfig {
        wide: true,
        ..narrow
    };
    assert_eq!(decay_shift(0, 20), 0);
    assert_eq!(decay_shift(1, 7), 1);
    assert_eq!(decay_shift(2, 7), 3);
    assert_eq!(decay_shift(3, 7), 7);
    let mut b = Block {
        n: 12,
        s: 0,
        k: 9,
        kb: 3,
        ..Block::default()
    };
    b.z[..12].copy_from_slice(&[
        700, -300, 40_000, -90_000, 25_000, 9_000, -4_000, 1_500, -600, 200, -90, 30,
    ]);
    assert_eq!(b.bit_len(&wide), b.bit_len(&narrow) + 3);
    for kb in 0..=MAX_WIDE_GOLOMB {
        for kd in 0..=MAX_DECAY {
            let blk = Block { kb, kd, ..b };
            assert_eq!(blk.order(1, 2), u32::from(kb));
            assert_eq!(
                blk.order(1, 11),
                u32::from(kb).saturating_sub(decay_shift(kd, 9))
            );
            let mut buf = [0u8; 128];
            let mut w = BitWriter::new(&mut buf);
            blk.write(&wide, false, &mut w).unwrap();
            let bits = w.position();
            assert_eq!(bits as u32, blk.bit_len(&wide));
            let mut rd = BitReader::with_bits(&buf, bits);
            assert_eq!(Block::read(&wide, false, &mut rd).unwrap(), blk);
            let mut rd = BitReader::with_bits(&buf, bits);
            let mut skipped = Block::default();
            Block::read_into(&wide, false, &mut rd, &mut skipped, false).unwrap();
            assert_eq!(rd.position(), bits, "kb {kb} kd {kd}");
        }
    }
}

/// A row with a time law round-trips, costs what `bit_len` says (its
/// blocks spend no warp bit), and the decoder builds segments on the
/// law; a law out of range, or in a C2 stream, is a typed error.
#[test]
fn law_rows_round_trip_and_bad_laws_are_refused() {
    let c = StreamConfig {
        warps: true,
        laws: true,
        ..cfg(2)
    };
    let law = Law {
        ta: 900,
        te: 1000,
        s0: 40,
        s1: 7,
    };
    let mut row = Row {
        members: 0b11,
        law: Some(law),
        ..Row::default()
    };
    row.ticks[..2].copy_from_slice(&[300, 300]);
    row.blocks[0] = Block {
        n: 4,
        s: 1,
        k: 3,
        kb: 2,
        ..Block::default()
    };
    row.blocks[0].z[..4].copy_from_slice(&[9, -4, 2, 1]);
    let b = row.blocks[0];
    assert_eq!(b.bit_len_in(&c, true) + 1, b.bit_len(&c));
    assert_eq!(
        row.bit_len(&c),
        law_len(Some(&law)) + span_len(&c, 300, None) + 1 + b.bit_len_in(&c, true) + 1
    );
    let mut buf = [0u8; 64];
    let mut w = BitWriter::new(&mut buf);
    row.write(&c, &mut w).unwrap();
    let bits = w.position();
    assert_eq!(bits as u32, row.bit_len(&c));
    let mut rd = BitReader::with_bits(&buf, bits);
    assert_eq!(Row::read(&c, 0b11, &mut rd).unwrap(), row);
    let mut dec = StreamDecoder::new(0.0);
    dec.start(&StartRecord::at_rest(c, [0; MAX_JOINTS]));
    let mut segs = [Segment::hold(0.0, 1.0, State::default(), c.cont); MAX_JOINTS];
    dec.row(&row, &mut segs).unwrap();
    assert_eq!(segs[0].law, Some(law));
    assert_eq!(segs[1].law, None, "a hold runs on no law");
    // Out of range: ta + te > 4096, a speed above 1024, a law under C2.
    for (ta, te, s0) in [(3000u64, 2000u64, 1u64), (100, 100, 16385)] {
        let mut buf = [0u8; 16];
        let mut w = BitWriter::new(&mut buf);
        w.bit(true).unwrap();
        w.bits(ta, 12).unwrap();
        w.bits(te, 12).unwrap();
        w.eg(s0, LAW_SPEED_K).unwrap();
        w.eg(0, LAW_SPEED_K).unwrap();
        let n = w.position();
        let mut rd = BitReader::with_bits(&buf, n);
        assert_eq!(read_law(&c, &mut rd), Err(StreamError::BadLaw));
    }
    let c2 = StreamConfig {
        cont: Continuity::C2,
        ..c
    };
    let mut buf = [0u8; 32];
    let mut w = BitWriter::new(&mut buf);
    StartRecord::at_rest(c2, [0; MAX_JOINTS])
        .write(&mut w)
        .unwrap();
    let n = w.position();
    let mut rd = BitReader::with_bits(&buf, n);
    assert_eq!(StartRecord::read(&mut rd), Err(StreamError::BadLaw));
}

/// Predictor tables round-trip through the start record and malformed
/// ones are refused; a predicted block carries its bit only where its
/// predictors are members with its span, and decodes to its residual
/// plus the predictors' weighted coefficients on their warp.
#[test]
fn predicted_blocks_round_trip_and_add_their_predictors() {
    let mut pred = Predictors::default();
    pred.minus[2] = 0b011;
    assert!(pred.is_valid(3));
    let c = StreamConfig {
        warps: true,
        pred,
        ..cfg(3)
    };
    let st = StartRecord {
        config: c,
        p0: [5, -7, 9, 0, 0, 0, 0, 0],
        v0: [0, 40_000, -3, 0, 0, 0, 0, 0],
    };
    let mut buf = [0u8; 64];
    let mut w = BitWriter::new(&mut buf);
    st.write(&mut w).unwrap();
    let n = w.position();
    assert_eq!(n as u32, st.bit_len());
    let mut rd = BitReader::with_bits(&buf, n);
    assert_eq!(StartRecord::read(&mut rd).unwrap(), st);
    // Weight code 3 is reserved; a predicted joint needs a predictor.
    for bad in [
        [true, true, true, true, true],
        [true, true, false, false, false],
    ] {
        let mut buf = [0u8; 4];
        let mut w = BitWriter::new(&mut buf);
        // Three joints: flag, joint 1 has predictors (2 bits), ...
        for &bit in &bad {
            w.bit(bit).unwrap();
        }
        w.bits(0, 8).unwrap();
        let n = w.position();
        let mut rd = BitReader::with_bits(&buf, n);
        assert_eq!(Predictors::read(3, &mut rd), Err(StreamError::BadPredictor));
    }
    let mut row = Row {
        members: 0b111,
        ..Row::default()
    };
    row.ticks[..3].copy_from_slice(&[40, 40, 40]);
    for (j, z) in [(0, [30i64, -2, 5]), (1, [-12, 4, 1])] {
        row.blocks[j] = Block {
            n: 3,
            s: 0,
            k: 3,
            kb: 2,
            warp: 3,
            ..Block::default()
        };
        row.blocks[j].z[..3].copy_from_slice(&z);
    }
    row.blocks[2] = Block {
        n: 2,
        s: 2,
        k: 1,
        pred: true,
        ..Block::default()
    };
    row.blocks[2].z[..2].copy_from_slice(&[1, -1]);
    assert!(row.predictable(&c, 2));
    let mut buf = [0u8; 64];
    let mut w = BitWriter::new(&mut buf);
    row.write(&c, &mut w).unwrap();
    let n = w.position();
    assert_eq!(n as u32, row.bit_len(&c));
    let mut rd = BitReader::with_bits(&buf, n);
    assert_eq!(Row::read(&c, 0b111, &mut rd).unwrap(), row);
    let mut dec = StreamDecoder::new(0.0);
    dec.start(&st);
    let mut segs = [Segment::hold(0.0, 1.0, State::default(), c.cont); MAX_JOINTS];
    dec.row(&row, &mut segs).unwrap();
    let step = |s| c.step(s);
    for i in 0..3 {
        let own = if i < 2 {
            row.blocks[2].z[i] as f64 * step(2)
        } else {
            0.0
        };
        let want = own - segs[0].c[i] - segs[1].c[i];
        assert_eq!(segs[2].c[i], want, "coefficient {i}");
    }
    assert_eq!(segs[2].n, 3);
    assert_eq!(segs[2].warp, 3.0 / 8.0);
    // Each joint's own decoder builds its segment alone, the same bits.
    for j in 0..3 {
        let mut jd = JointDecoder::new(j as u8, 0.0);
        jd.start(&st).unwrap();
        assert_eq!(jd.row(&row, None).unwrap(), Some(segs[j]), "joint {j}");
        assert_eq!(jd.state(), segs[j].end_state());
    }
    assert!(JointDecoder::new(3, 0.0).start(&st).is_err());
    // A predictor with another span: no prediction bit, no prediction.
    row.ticks[1] = 41;
    assert!(!row.predictable(&c, 2));
}

/// Three joints with their own spans: rows carry exactly the joints
/// whose segments end first, and a span equal to the previous member's
/// costs one bit.
#[test]
fn per_joint_spans_round_trip_and_schedule_members() {
    let c = cfg(3);
    let mut sched = Schedule::new(3);
    assert_eq!(sched.members(), 0b111);
    let mut rows = alloc::vec::Vec::new();
    // Row 0: spans 10, 10, 4 → the third costs flag + code.
    let mut r0 = Row {
        members: sched.members(),
        ..Row::default()
    };
    r0.ticks[..3].copy_from_slice(&[10, 10, 4]);
    r0.blocks[1] = Block {
        n: 2,
        s: 1,
        k: 2,
        ..Block::default()
    };
    r0.blocks[1].z[..2].copy_from_slice(&[3, -5]);
    assert_eq!(
        r0.bit_len(&c),
        span_len(&c, 10, None)
            + 1
            + span_len(&c, 4, Some(10))
            + r0.blocks.iter().take(3).map(|b| b.bit_len(&c)).sum::<u32>()
    );
    sched.advance(&r0);
    rows.push(r0);
    // Now only joint 2 ends first (tick 4).
    assert_eq!(sched.start(), 4);
    assert_eq!(sched.members(), 0b100);
    let mut r1 = Row {
        members: sched.members(),
        ..Row::default()
    };
    r1.ticks[2] = 6;
    sched.advance(&r1);
    rows.push(r1);
    assert_eq!(sched.members(), 0b111);
    assert_eq!(sched.horizon(), 10);
    let mut buf = [0u8; 64];
    let mut w = BitWriter::new(&mut buf);
    for r in &rows {
        r.write(&c, &mut w).unwrap();
    }
    let bits = w.position();
    assert_eq!(bits as u32, rows.iter().map(|r| r.bit_len(&c)).sum::<u32>());
    let mut rd = BitReader::with_bits(&buf, bits);
    let mut s2 = Schedule::new(3);
    for r in &rows {
        let got = Row::read(&c, s2.members(), &mut rd).unwrap();
        assert_eq!(&got, r);
        s2.advance(&got);
    }
    assert_eq!(rd.remaining(), 0);
}

#[test]
fn decoder_refuses_a_row_with_other_members() {
    let c = cfg(2);
    let mut dec = StreamDecoder::new(0.0);
    dec.start(&StartRecord::at_rest(c, [0; MAX_JOINTS]));
    let mut segs = [Segment::hold(0.0, 1.0, State::default(), c.cont); MAX_JOINTS];
    let mut r = Row {
        members: 0b11,
        ..Row::default()
    };
    r.ticks[1] = 3;
    assert_eq!(dec.row(&r, &mut segs), Ok(0b11));
    // Joint 0 ends at tick 1, joint 1 at tick 3: only joint 0 is due.
    let wrong = Row::default();
    assert_eq!(
        dec.row(&wrong, &mut segs),
        Err(StreamError::Members {
            expected: 0b01,
            found: 0xFF
        })
    );
    assert_eq!(dec.next_start(), 1e-3);
}

/// A law's knots fit their 12-bit fields: the extreme valid laws (braking
/// or ramping over the whole segment, 4095/4096 of it) round-trip, and a
/// knot of 4096 (which the field cannot hold, and which the law search once
/// produced: a Ruckig S-curve stream that did not decode) is not valid.
#[test]
fn law_knots_fit_their_fields() {
    for (ta, te, s0, s1) in [
        (0, 4095, 0, 3),
        (4095, 0, 5, 0),
        (2048, 2048, 1, 2),
        (4095, 1, 0, 0),
    ] {
        let law = Law { ta, te, s0, s1 };
        assert!(law.is_valid(), "{law:?}");
        let mut buf = [0u8; 16];
        let mut w = BitWriter::new(&mut buf);
        super::law::write_law(Some(&law), &mut w).unwrap();
        let bits = w.position();
        let mut rd = BitReader::with_bits(&buf, bits);
        assert_eq!(read_law(&cfg(1), &mut rd).unwrap(), Some(law));
        assert_eq!(rd.remaining(), 0);
    }
    for (ta, te) in [(0, 4096), (4096, 0)] {
        assert!(
            !Law {
                ta,
                te,
                s0: 0,
                s1: 0
            }
            .is_valid(),
            "{ta} {te}"
        );
    }
}

proptest::proptest! {
    /// A joint's own decoder builds the segments of the stream decoder bit
    /// for bit on predicted rows (which it computes in integers): every
    /// predictor pattern, nesting, step exponents and coefficients up to
    /// the largest a stream carries, warps and a time law.
    #[test]
    fn joint_decoder_predicts_as_the_stream_decoder_bit_for_bit(
        joints in 2u8..=6,
        weights in proptest::collection::vec(0u8..3, 15),
        blocks in proptest::collection::vec(
            (0u8..=(MAX_COEFS as u8), 0u8..=MAX_STEP_EXP, -MAX_WARP..=MAX_WARP, proptest::bool::ANY,
             proptest::collection::vec(-MAX_COEF_MAGNITUDE..=MAX_COEF_MAGNITUDE, MAX_COEFS)),
            6,
        ),
        law in proptest::bool::ANY,
        small in proptest::bool::ANY,
        wild in 0u8..8,
    ) {
        let mut pred = Predictors::default();
        let mut w = weights.iter();
        for j in 1..usize::from(joints) {
            for m in 0..j {
                match w.next().copied().unwrap_or(0) {
                    1 => pred.plus[j] |= 1 << m,
                    2 => pred.minus[j] |= 1 << m,
                    _ => {}
                }
            }
        }
        proptest::prop_assume!(pred.is_valid(joints));
        let c = StreamConfig { warps: true, laws: law, pred, wide: law, ..cfg(joints) };
        let st = StartRecord { config: c, p0: [3, -1, 4, -1, 5, -9, 0, 0], v0: [0, 2_000, 0, -77, 0, 1, 0, 0] };
        let mut row = Row {
            members: (1u16 << joints) as u8 - 1,
            law: law.then_some(Law { ta: 900, te: 1000, s0: 40, s1: 7 }),
            ..Row::default()
        };
        for (j, (n, s, warp, p, z)) in blocks.iter().enumerate().take(usize::from(joints)) {
            row.ticks[j] = 40;
            let mut b = Block { n: *n, s: *s, k: 3, kb: 2, warp: *warp, pred: *p, ..Block::default() };
            for (o, &v) in b.z.iter_mut().zip(z) {
                // Small coefficients too: the common case, where sums cancel.
                *o = if small { v % 64 } else { v };
            }
            if usize::from(wild) == j {
                // A row built by hand beyond a stream's range (the float
                // path then): a huge coefficient and step exponent.
                b.z[0] = (1 << 60) + 3;
                b.s = MAX_STEP_EXP + 3;
            }
            row.blocks[j] = b;
        }
        let mut dec = StreamDecoder::new(0.0);
        dec.start(&st);
        let mut segs = [Segment::hold(0.0, 1.0, State::default(), c.cont); MAX_JOINTS];
        dec.row(&row, &mut segs).unwrap();
        for j in 0..usize::from(joints) {
            let mut jd = JointDecoder::new(j as u8, 0.0);
            jd.start(&st).unwrap();
            let own = jd.row(&row, None).unwrap().unwrap();
            let want = &segs[j];
            proptest::prop_assert_eq!(own.n, want.n, "joint {}", j);
            for i in 0..MAX_COEFS {
                proptest::prop_assert_eq!(own.c[i].to_bits(), want.c[i].to_bits(), "joint {} coefficient {}", j, i);
            }
            proptest::prop_assert_eq!(own.warp.to_bits(), want.warp.to_bits());
            proptest::prop_assert_eq!(own.law, want.law);
            proptest::prop_assert_eq!(jd.state(), want.end_state());
        }
    }
}

/// A joint needs its own coefficients and, through each predictor, the
/// predictors' own, transitively; nothing of joints that predict it.
#[test]
fn a_joint_needs_its_predictors_transitively() {
    let mut pred = Predictors::default();
    pred.minus[4] = 0b0110;
    pred.plus[2] = 0b0001;
    assert!(pred.is_valid(6));
    assert_eq!(pred.needs(0), 0b00001);
    assert_eq!(pred.needs(1), 0b00010);
    assert_eq!(pred.needs(2), 0b00101);
    assert_eq!(pred.needs(4), 0b10111);
    assert_eq!(pred.needs(5), 0b100000);
    assert_eq!(Predictors::default().needs(7), 1 << 7);
}

/// A profile stream: the start record's continuity code 3 reads back as C2
/// with profiles; profile and ordinary blocks round-trip in one row and
/// cost what `bit_len` says; the decoders build the same segments, the
/// second block reusing the first one's jerk; and the segment's phases
/// start where the lengths say.
#[test]
fn profile_blocks_round_trip_and_decode_with_the_joints_last_jerk() {
    use crate::poly::{MAX_PHASES, PHASE_UNIT};
    let c = StreamConfig {
        cont: Continuity::C2,
        profiles: true,
        ..cfg(2)
    };
    let start = StartRecord::at_rest(c, [3, -7, 0, 0, 0, 0, 0, 0]);
    let mut buf = [0u8; 256];
    let mut w = BitWriter::new(&mut buf);
    start.write(&mut w).unwrap();
    let bits = w.position();
    let mut rd = BitReader::with_bits(&buf, bits);
    let back = StartRecord::read(&mut rd).unwrap();
    assert_eq!(back, start);
    assert_eq!(back.config.cont, Continuity::C2);
    let mut dir = [0i8; MAX_PHASES];
    dir[..4].copy_from_slice(&[1, 0, -1, 0]);
    let mut len = [0u32; MAX_PHASES];
    len[..3].copy_from_slice(&[1600, 3200, 1600]);
    let first = ProfileBlock {
        jerk: Some(2.5e-8f32.to_bits()),
        n: 4,
        dir,
        len,
        k: 9,
        res: MAX_PROFILE_RES,
    };
    let again = ProfileBlock {
        jerk: None,
        ..first
    };
    let mut r0 = Row {
        members: 0b11,
        ..Row::default()
    };
    r0.ticks[..2].copy_from_slice(&[10, 10]);
    r0.blocks[0].profile = Some(first);
    // Joint 1: an ordinary block (its profile bit is 0).
    r0.blocks[1] = Block {
        n: 3,
        s: 0,
        k: 2,
        ..Block::default()
    };
    r0.blocks[1].z[..3].copy_from_slice(&[4, -1, 2]);
    let mut r1 = Row {
        members: 0b11,
        ..Row::default()
    };
    r1.ticks[..2].copy_from_slice(&[8, 8]);
    r1.blocks[0].profile = Some(again);
    let mut w = BitWriter::new(&mut buf);
    for r in [&r0, &r1] {
        r.write(&c, &mut w).unwrap();
    }
    let bits = w.position();
    assert_eq!(bits as u32, r0.bit_len(&c) + r1.bit_len(&c));
    // Coarser lengths: the same phases at res 4 (units of 8).
    let coarse = ProfileBlock {
        len: core::array::from_fn(|i| len[i] / 8),
        res: 4,
        ..again
    };
    assert_eq!(coarse.coded_len(), again.coded_len());
    // The jerk is coded once: 32 bits and a flag, then the flag alone.
    assert_eq!(
        r0.blocks[0].bit_len_in(&c, false),
        r1.blocks[0].bit_len_in(&c, false) + 32
    );
    let mut rd = BitReader::with_bits(&buf, bits);
    let got0 = Row::read(&c, 0b11, &mut rd).unwrap();
    let got1 = Row::read(&c, 0b11, &mut rd).unwrap();
    assert_eq!((got0, got1), (r0, r1));
    let mut dec = StreamDecoder::new(0.0);
    dec.start(&start);
    let mut segs = [Segment::hold(0.0, 1.0, State::default(), c.cont); MAX_JOINTS];
    dec.row(&r0, &mut segs).unwrap();
    let p = segs[0].profile.expect("a profile segment");
    assert_eq!(p.jerk, 2.5e-8);
    assert_eq!(&p.start[..4], &[0, 1600, 4800, 6400]);
    assert_eq!(p.ticks, 10);
    assert!(p.is_valid());
    assert!(segs[1].profile.is_none());
    let mut jd = JointDecoder::new(0, 0.0);
    jd.start(&start).unwrap();
    assert_eq!(jd.row(&r0, None).unwrap(), Some(segs[0]));
    dec.row(&r1, &mut segs).unwrap();
    assert_eq!(segs[0].profile.map(|p| p.jerk), Some(2.5e-8));
    assert_eq!(jd.row(&r1, None).unwrap(), Some(segs[0]));
    assert!(u64::from(p.start[3]) < 10 * u64::from(PHASE_UNIT));
}

/// Profile blocks out of range are refused whole: phases longer than the
/// segment, a jerk that is not positive, more phases than the format
/// holds, a previous jerk the joint never had, a profile where the stream
/// has none.
#[test]
fn bad_profile_blocks_are_refused() {
    use crate::poly::MAX_PHASES;
    let c = StreamConfig {
        cont: Continuity::C2,
        profiles: true,
        ..cfg(1)
    };
    let mut len = [0u32; MAX_PHASES];
    len[0] = 64 * 5;
    let ok = ProfileBlock {
        jerk: Some(1e-8f32.to_bits()),
        n: 2,
        dir: [0; MAX_PHASES],
        len,
        k: 4,
        res: 0,
    };
    let write = |r: &Row, buf: &mut [u8]| {
        let mut w = BitWriter::new(buf);
        r.write(&c, &mut w).unwrap();
        w.position()
    };
    let row = |pb: ProfileBlock, ticks: u32| {
        let mut r = Row {
            members: 1,
            ..Row::default()
        };
        r.ticks[0] = ticks;
        r.blocks[0].profile = Some(pb);
        r
    };
    let mut buf = [0u8; 128];
    // Five ticks of phase in a five-tick segment: the last phase is empty.
    let n = write(&row(ok, 5), &mut buf);
    let mut rd = BitReader::with_bits(&buf, n);
    assert_eq!(Row::read(&c, 1, &mut rd), Err(StreamError::BadProfile));
    let n = write(&row(ok, 6), &mut buf);
    let mut rd = BitReader::with_bits(&buf, n);
    assert!(Row::read(&c, 1, &mut rd).is_ok());
    for bad in [
        ProfileBlock {
            jerk: Some((-1e-8f32).to_bits()),
            ..ok
        },
        ProfileBlock {
            jerk: Some(f32::NAN.to_bits()),
            ..ok
        },
    ] {
        let n = write(&row(bad, 6), &mut buf);
        let mut rd = BitReader::with_bits(&buf, n);
        assert_eq!(Row::read(&c, 1, &mut rd), Err(StreamError::BadProfile));
    }
    // Thirteen phases: a count the reader refuses.
    let mut w = BitWriter::new(&mut buf);
    w.eg(9, 8).unwrap(); // span − 1
    w.bit(true).unwrap(); // profile
    w.bit(false).unwrap(); // own jerk
    w.bits(u64::from(1e-8f32.to_bits()), 32).unwrap();
    w.eg(MAX_PHASES as u64, 2).unwrap();
    let n = w.position();
    let mut rd = BitReader::with_bits(&buf, n);
    assert_eq!(Row::read(&c, 1, &mut rd), Err(StreamError::BadProfile));
    // The joint's previous jerk, before it had one: the decoders refuse
    // the row and stay where they were.
    let start = StartRecord::at_rest(c, [0; MAX_JOINTS]);
    let mut dec = StreamDecoder::new(0.0);
    dec.start(&start);
    let mut segs = [Segment::hold(0.0, 1.0, State::default(), c.cont); MAX_JOINTS];
    let reuse = row(ProfileBlock { jerk: None, ..ok }, 6);
    assert_eq!(dec.row(&reuse, &mut segs), Err(StreamError::NoJerk));
    assert_eq!(dec.next_start(), 0.0);
    let mut jd = JointDecoder::new(0, 0.0);
    jd.start(&start).unwrap();
    assert_eq!(jd.row(&reuse, None), Err(StreamError::NoJerk));
    assert_eq!(jd.schedule().start(), 0);
    // A profile in a stream without profiles.
    let plain = StreamConfig {
        cont: Continuity::C2,
        ..cfg(1)
    };
    let mut dec = StreamDecoder::new(0.0);
    dec.start(&StartRecord::at_rest(plain, [0; MAX_JOINTS]));
    assert_eq!(
        dec.row(&row(ok, 6), &mut segs),
        Err(StreamError::BadProfile)
    );
}
