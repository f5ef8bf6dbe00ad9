//! Frame timing against the table in the CAN-FD reference, message round
//! trips, golden bytes, and strict decoding of mutated frames.

use mdlg_wire::candump::{parse_line, write_line};
use mdlg_wire::msg::{decode, encode, Command, Fault, Message, Status};
use mdlg_wire::timing::{best_bits, exact_bits, worst_bits};
use mdlg_wire::FdFrame;
use proptest::prelude::*;

#[test]
fn frame_lengths_match_the_reference_table() {
    // payload, best, worst, µs at 1/5 Mbit/s, µs at 1/8 Mbit/s
    for (len, best, worst, t15, t18) in [
        (8usize, 126u32, 147u32, 56.6, 48.1),
        (24, 259, 312, 89.6, 68.8),
        (32, 323, 392, 105.6, 78.8),
        (64, 579, 712, 169.6, 118.8),
    ] {
        assert_eq!(best_bits(len).total(), best, "{len} B best");
        let w = worst_bits(len);
        assert_eq!(w.total(), worst, "{len} B worst");
        assert!(
            (w.seconds(1e6, 5e6) * 1e6 - t15).abs() < 0.05,
            "{len} B at 1/5"
        );
        assert!(
            (w.seconds(1e6, 8e6) * 1e6 - t18).abs() < 0.06,
            "{len} B at 1/8"
        );
    }
}

#[test]
fn exact_stuffing_lies_between_best_and_worst_and_counts_runs() {
    // All-zero payload: long runs of equal bits, many stuff bits.
    let z = FdFrame::new(0x000, &[0u8; 8]).unwrap();
    let e = exact_bits(&z);
    assert!(e.total() > best_bits(8).total() && e.total() <= worst_bits(8).total());
    // 0x55 alternates: no stuff bit in the data field.
    let a = FdFrame::new(0x555, &[0x55; 8]).unwrap();
    assert_eq!(exact_bits(&a).data, best_bits(8).data);
    // SOF 0 + id 0x000 = twelve zeros, then RRS, IDE 0: stuff bits in the
    // arbitration phase count at the nominal rate.
    assert!(e.nominal > best_bits(8).nominal);
}

#[test]
fn messages_round_trip_and_have_stable_bytes() {
    let msgs = [
        Message::EmergencyStop { source: 3 },
        Message::Control {
            cmd: Command::Start,
            at_us: 123_456,
        },
        Message::TimeSync {
            seq: 7,
            time_ns: 0x0012_3456_789A,
        },
        Message::Status(Status {
            joint: 2,
            fault: Fault::FollowingError,
            buffer: 5,
            next_seq: 0,
            started: true,
            ended: false,
            position_urad: -523_598,
            following_error_nrad: 1500,
            auth_rejected: 0,
        }),
    ];
    let golden: [&[u8]; 4] = [
        &[0x03],
        &[0x01, 0, 0, 0, 0x40, 0xE2, 0x01, 0x00],
        &[0x07, 0x9A, 0x78, 0x56, 0x34, 0x12, 0x00, 0x00],
        &[
            0x12, 0x01, 0x05, 0x00, 0xB2, 0x02, 0xF8, 0xFF, 0xDC, 0x05, 0x00, 0x00,
        ],
    ];
    for (m, g) in msgs.iter().zip(golden) {
        let f = encode(m).unwrap();
        assert_eq!(f.data(), g, "{m:?}");
        assert_eq!(decode(&f).unwrap(), *m);
    }
    assert_eq!(encode(&msgs[3]).unwrap().id(), 0x202);
}

#[test]
fn strict_decoding_names_the_problem() {
    use mdlg_wire::msg::DecodeError::*;
    assert_eq!(
        decode(&FdFrame::new(0x7FF, &[]).unwrap()),
        Err(UnknownId(0x7FF))
    );
    assert!(matches!(
        decode(&FdFrame::new(0x010, &[1, 0, 0]).unwrap()),
        Err(BadLength {
            expected: 8,
            actual: 3,
            ..
        })
    ));
    assert_eq!(
        decode(&FdFrame::new(0x010, &[9, 0, 0, 0, 0, 0, 0, 0]).unwrap()),
        Err(BadCommand(9))
    );
    assert_eq!(
        decode(&FdFrame::new(0x010, &[1, 1, 0, 0, 0, 0, 0, 0]).unwrap()),
        Err(Reserved)
    );
    let mut st = [0u8; 12];
    st[0] = 1;
    st[1] = 99;
    assert_eq!(
        decode(&FdFrame::new(0x201, &st).unwrap()),
        Err(BadFault(99))
    );
    // Byte 0 of a status: the joint in the low nibble, flags above it, the
    // top two bits reserved.
    st[1] = 0;
    for (b0, ok) in [
        (0x01, true),
        (0x31, true),
        (0x02, false),
        (0x41, false),
        (0x81, false),
    ] {
        st[0] = b0;
        assert_eq!(
            decode(&FdFrame::new(0x201, &st).unwrap()).is_ok(),
            ok,
            "{b0:#x}"
        );
    }
    assert!(
        FdFrame::new(0x100, &[0; 9]).is_err(),
        "9 bytes is not a CAN-FD length"
    );
    assert!(FdFrame::new(0x800, &[]).is_err(), "not an 11-bit id");
}

#[test]
fn candump_lines_round_trip() {
    let f = FdFrame::new(0x100, &[0xDE, 0xAD, 0xBE, 0xEF, 0, 1, 2, 3, 4, 5, 6, 7]).unwrap();
    let mut s = String::new();
    write_line(&mut s, 1_700_000_000_123_456, "can0", &f).unwrap();
    assert_eq!(s, "(1700000000.123456) can0 100##1DEADBEEF0001020304050607");
    let (t, iface, g) = parse_line(&s).unwrap();
    assert_eq!((t, iface, g), (1_700_000_000_123_456, "can0", f));
    for bad in [
        "",
        "(1.0) can0 100##1",
        "(1.000000) can0 100#DEAD",
        "(1.000000) can0 1000##1",
        "(1.000000) can0 100##1ABC",
        "(1.000000) can0 100##1",
    ] {
        let r = parse_line(bad);
        if bad == "(1.000000) can0 100##1" {
            assert!(r.is_ok(), "an empty FD frame is valid");
        } else {
            assert!(r.is_err(), "{bad:?} should fail");
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(20_000))]
    /// Any payload on any identifier decodes to a message or a typed error.
    #[test]
    fn decode_never_panics(id in 0u16..0x800, len_i in 0usize..16, bytes in prop::collection::vec(any::<u8>(), 64)) {
        let len = usize::from(mdlg_wire::frame::DLC_LEN[len_i]);
        let f = FdFrame::new(id, &bytes[..len]).unwrap();
        let _ = decode(&f);
        let e = exact_bits(&f);
        prop_assert!(e.total() >= best_bits(len).total() && e.total() <= worst_bits(len).total());
    }

    /// Any line of text parses or fails with a typed error.
    #[test]
    fn candump_parse_never_panics(s in "\\PC{0,80}") {
        let _ = parse_line(&s);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(5_000))]
    /// A setup transfer with frames dropped, repeated, reordered or bit-flipped
    /// never panics, and whatever the reader hands out as complete is
    /// exactly the data sent (the CRC-32 and the strict chunk rules refuse
    /// the rest).
    #[test]
    fn mutated_setup_transfers_deliver_exact_data_or_nothing(
        data in prop::collection::vec(any::<u8>(), 0..400),
        ops in prop::collection::vec((0u8..4, any::<u16>(), any::<u16>()), 0..12),
    ) {
        use mdlg_wire::setup::{pack_setup, Progress, SetupReader};
        let mut frames = Vec::new();
        pack_setup(3, 9, &data, |f| frames.push(f)).unwrap();
        for (op, a, b) in ops {
            if frames.is_empty() {
                break;
            }
            let i = usize::from(a) % frames.len();
            match op {
                0 => { frames.remove(i); }
                1 => { let f = frames[i]; frames.insert(usize::from(b) % (frames.len() + 1), f); }
                2 => { let j = usize::from(b) % frames.len(); frames.swap(i, j); }
                _ => {
                    let mut d = frames[i].data().to_vec();
                    let bit = usize::from(b) % (d.len() * 8);
                    d[bit / 8] ^= 1 << (bit % 8);
                    frames[i] = FdFrame::new(frames[i].id(), &d).unwrap();
                }
            }
        }
        let mut buf = [0u8; 512];
        let mut rd = SetupReader::new(&mut buf);
        for f in &frames {
            if let Ok(Progress::Complete { len, content, .. }) = rd.on_frame(f) {
                let (_, c, got) = rd.data().unwrap();
                prop_assert_eq!(c, content);
                prop_assert_eq!(got.len(), len);
                // A flipped header can announce another transfer; the data
                // itself is what was sent, or the CRC would have refused it.
                if content == 9 && len == data.len() {
                    prop_assert_eq!(got, &data[..]);
                }
            }
        }
    }
}

/// A start record and `n_rows` rows of varied lengths (3 joints).
fn stream_of(n_rows: usize) -> (mdlg_core::stream::StartRecord, Vec<mdlg_core::stream::Row>) {
    use mdlg_core::poly::Continuity;
    use mdlg_core::stream::{Block, Row, StartRecord, StreamConfig};
    let cfg = StreamConfig {
        joints: 3,
        cont: Continuity::C1,
        exp: -14,
        tick_us: 1000,
        span_k: 8,
        atoms: None,
        warps: false,
        laws: false,
        pred: Default::default(),
        wide: false,
        profiles: false,
    };
    let start = StartRecord {
        config: cfg,
        p0: [12_345, -678, 9, 0, 0, 0, 0, 0],
        v0: [0, 0, 4_321, 0, 0, 0, 0, 0],
    };
    let rows: Vec<Row> = (0..n_rows)
        .map(|i| {
            let mut r = Row {
                members: 0b111,
                ..Row::default()
            };
            for j in 0..3 {
                r.ticks[j] = 10 + (i % 7) as u32;
                let n = ((i + j) % 5) as u8;
                if n > 0 {
                    let mut b = Block {
                        n: n + 1,
                        s: 1,
                        k: 3,
                        // Coded only with bubbles (n > r + 1).
                        kb: if n + 1 > 2 { 2 } else { 0 },
                        ..Block::default()
                    };
                    for (c, z) in b.z.iter_mut().take(usize::from(n) + 1).enumerate() {
                        *z = ((i * 31 + j * 7 + c * 13) % 97) as i64 - 48;
                    }
                    r.blocks[j] = b;
                }
            }
            r
        })
        .collect();
    (start, rows)
}

/// Both packings carry the same rows, which a joint's reader takes back
/// exactly; every frame has a valid CAN-FD length; the payload-saving
/// packing never carries more payload bytes than 64-byte frames, and for
/// some stream lengths fewer.
#[test]
fn both_packings_deliver_every_row_and_min_payload_pays_least() {
    use mdlg_core::stream::Schedule;
    use mdlg_wire::msg::{pack_stream_with, Packing, SegmentReader};
    let mut saved = 0;
    for n_rows in 0..60usize {
        let (start, rows) = stream_of(n_rows);
        let mut payload = [0usize; 2];
        for (pi, packing) in [Packing::Full, Packing::MinPayload].into_iter().enumerate() {
            let mut frames = Vec::new();
            pack_stream_with(&start, &rows, packing, |f| frames.push(f)).unwrap();
            let mut reader = SegmentReader::new();
            let mut got = Vec::new();
            let mut st = None;
            for f in &frames {
                assert!(mdlg_wire::frame::DLC_LEN.contains(&(f.data().len() as u8)));
                payload[pi] += f.data().len();
                let Message::Segments(s) = decode(f).unwrap() else {
                    panic!("not a segment frame")
                };
                reader
                    .read(&s, |s| st = Some(*s), |r| got.push(*r))
                    .unwrap_or_else(|e| panic!("{n_rows} rows, {packing:?}: {e}"));
            }
            assert_eq!(st, Some(start));
            assert_eq!(got, rows, "{n_rows} rows, {packing:?}");
            let mut sched = Schedule::new(3);
            for r in &got {
                sched.advance(r);
            }
            assert_eq!(reader.schedule(), &sched);
        }
        assert!(payload[1] <= payload[0], "{n_rows} rows: {payload:?}");
        saved += payload[0] - payload[1];
    }
    assert!(saved > 0);
}

/// Rows packed one at a time, with early flushes where a master needs them
/// sent before a frame fills: the reader gets every row once, in order; with
/// no flush the frames are exactly `pack_stream`'s.
#[test]
fn the_segment_packer_delivers_every_row_with_or_without_early_flushes() {
    use mdlg_wire::msg::{pack_stream, SegmentPacker, SegmentReader};
    for n_rows in [0usize, 1, 7, 40] {
        let (start, rows) = stream_of(n_rows);
        for flush_every in [0usize, 1, 3, 5] {
            let mut p = SegmentPacker::new(&start).unwrap();
            let mut frames = Vec::new();
            for (i, r) in rows.iter().enumerate() {
                p.push(r, |f| frames.push(f)).unwrap();
                if flush_every > 0 && i % flush_every == 0 {
                    p.flush(|f| frames.push(f)).unwrap();
                }
            }
            p.flush(|f| frames.push(f)).unwrap();
            assert_eq!(p.next_seq() as usize, frames.len());
            if flush_every == 0 {
                let mut whole = Vec::new();
                pack_stream(&start, &rows, |f| whole.push(f)).unwrap();
                assert_eq!(frames, whole);
            }
            let mut reader = SegmentReader::new();
            let mut got = Vec::new();
            for f in &frames {
                let Message::Segments(s) = decode(f).unwrap() else {
                    panic!("not a segment frame")
                };
                reader
                    .read(&s, |_| {}, |r| got.push(*r))
                    .unwrap_or_else(|e| panic!("{n_rows} rows, flush {flush_every}: {e}"));
            }
            assert_eq!(got, rows, "{n_rows} rows, flush every {flush_every}");
        }
    }
}

/// Secured packing: every frame leaves its last 8 bytes for the trailer,
/// is marked secured, and gives back every row with `decode_with`; plain
/// `decode` refuses it (and `decode_with` a plain frame), so neither reader
/// misreads the other's frames.
#[test]
fn secured_packing_leaves_the_trailer_and_delivers_every_row() {
    use mdlg_wire::msg::{decode_with, pack_stream_with_trailer, DecodeError, SegmentReader};
    for n_rows in [0usize, 1, 7, 40] {
        let (start, rows) = stream_of(n_rows);
        let mut frames = Vec::new();
        pack_stream_with_trailer(&start, &rows, 8, |f| frames.push(f)).unwrap();
        let mut reader = SegmentReader::new();
        let mut got = Vec::new();
        for f in &frames {
            let d = f.data();
            assert!(d[d.len() - 8..].iter().all(|&b| b == 0));
            assert!(matches!(
                decode(f),
                Err(DecodeError::Secured { secured: true })
            ));
            let Message::Segments(s) = decode_with(f, 8).unwrap() else {
                panic!("not a segment frame")
            };
            reader
                .read(&s, |_| {}, |r| got.push(*r))
                .unwrap_or_else(|e| panic!("{n_rows} rows: {e}"));
        }
        assert_eq!(got, rows, "{n_rows} rows");
        let mut plain = Vec::new();
        mdlg_wire::msg::pack_stream(&start, &rows, |f| plain.push(f)).unwrap();
        assert!(frames.len() >= plain.len());
        assert!(matches!(
            decode_with(&plain[0], 8),
            Err(DecodeError::Secured { secured: false })
        ));
    }
}

/// Fixed-size messages with a trailer: zero-padded up to it, decoded back;
/// a non-zero pad byte is refused.
#[test]
fn fixed_messages_round_trip_with_a_trailer() {
    use mdlg_wire::msg::{decode_with, encode_with};
    let msgs = [
        Message::EmergencyStop { source: 3 },
        Message::Control {
            cmd: Command::Start,
            at_us: 123_456,
        },
        Message::TimeSync {
            seq: 9,
            time_ns: 987_654_321,
        },
        Message::Status(Status {
            joint: 2,
            fault: Fault::None,
            buffer: 4,
            next_seq: 5,
            started: true,
            ended: false,
            position_urad: -7,
            following_error_nrad: 11,
            auth_rejected: 300,
        }),
    ];
    for m in msgs {
        let f = encode_with(&m, 8).unwrap();
        assert_eq!(decode_with(&f, 8).unwrap(), m);
        assert!(decode(&f).is_err(), "{m:?}: a plain reader refuses it");
        if let Message::EmergencyStop { .. } = m {
            // 1 byte + pad 3 + trailer 8: byte 1 is padding.
            let mut d = f.data().to_vec();
            d[1] = 1;
            let bad = FdFrame::new(f.id(), &d).unwrap();
            assert!(decode_with(&bad, 8).is_err());
        }
    }
}

/// A secured setup transfer: every frame keeps its last 8 bytes for the
/// trailer (chunks of 53 bytes), and the reader told of the trailer takes
/// back exactly the data; a plain reader takes none of it.
#[test]
fn secured_setup_transfers_leave_the_trailer_and_deliver_the_data() {
    use mdlg_wire::setup::{pack_setup_with, Progress, SetupReader};
    for n in [0usize, 1, 52, 53, 54, 106, 400] {
        let data: Vec<u8> = (0..n).map(|i| (i * 7 + 3) as u8).collect();
        let mut frames = Vec::new();
        pack_setup_with(4, 2, &data, 8, |f| frames.push(f)).unwrap();
        assert_eq!(frames.len(), 1 + n.div_ceil(53));
        let mut buf = [0u8; 512];
        let mut rd = SetupReader::new(&mut buf);
        let mut done = false;
        for f in &frames {
            let d = f.data();
            assert!(d.len() >= 12 && d[d.len() - 8..].iter().all(|&b| b == 0));
            if let Progress::Complete { len, .. } = rd.on_frame_with(f, 8).unwrap() {
                assert_eq!(len, n);
                done = true;
            }
        }
        assert!(done, "{n} bytes");
        assert_eq!(rd.data().unwrap().2, &data[..]);
        let mut buf = [0u8; 512];
        let mut plain = SetupReader::new(&mut buf);
        assert!(
            plain.on_frame(&frames[0]).is_err(),
            "a 20-byte descriptor is not a plain one"
        );
    }
}

/// A reader reset in the middle of a stream (a row's head carried) reads
/// the stream again from frame 0 as a new one does; `peek` hands out the
/// rows `read` delivers, coefficients included, and changes nothing.
#[test]
fn a_reset_reader_is_a_new_one_and_peek_sees_whole_rows() {
    use mdlg_wire::msg::{pack_stream, SegmentReader};
    let (start, rows) = stream_of(40);
    let mut frames = Vec::new();
    pack_stream(&start, &rows, |f| frames.push(f)).unwrap();
    fn seg(f: &mdlg_wire::FdFrame) -> mdlg_wire::msg::Segments<'_> {
        match decode(f).unwrap() {
            Message::Segments(s) => s,
            _ => panic!("not a segment frame"),
        }
    }
    let mut reader = SegmentReader::new();
    let mut partial = 0;
    for f in &frames[..2] {
        reader.read(&seg(f), |_| {}, |_| partial += 1).unwrap();
    }
    assert!(partial < rows.len());
    reader.reset();
    let mut got = Vec::new();
    let mut peeked = Vec::new();
    for f in &frames {
        let s = seg(f);
        let next = reader.next_seq();
        reader.peek(&s, |r| peeked.push(*r)).unwrap();
        assert_eq!(reader.next_seq(), next, "peek changes nothing");
        reader.read(&s, |_| {}, |r| got.push(*r)).unwrap();
    }
    assert_eq!(got, rows);
    assert_eq!(peeked, rows);
}
