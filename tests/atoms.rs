//! Learned atoms: learned with faer's SVD, sent as a setup transfer, used by
//! the encoder only where they take fewer bits, and the bound holds on what
//! the joint-side decoder rebuilds with them.

use mdlg::gen::{generate, GenParams, Kind};
use mdlg::learn::{atoms_frames, encode_with_atoms, learn, SETUP_LEARNED_ATOMS};
use mdlg_core::encoder::{encode, play_with, EncoderParams};
use mdlg_core::poly::Continuity;
use mdlg_core::stream::{member_iter, LearnedAtoms, MAX_ATOMS};
use mdlg_wire::timing::exact_bits;

fn wire(e: &mdlg_core::encoder::Encoded) -> u64 {
    let mut f = Vec::new();
    mdlg_wire::msg::pack_stream(&e.start, &e.rows, |x| f.push(x)).unwrap();
    f.iter().map(|x| u64::from(exact_bits(x).total())).sum()
}

#[test]
fn learned_atoms_travel_in_setup_frames_and_keep_the_bound() {
    let train: Vec<_> = [1, 2]
        .iter()
        .map(|&seed| {
            generate(
                Kind::Demo,
                &GenParams {
                    seed,
                    duration: 3.0,
                    ..GenParams::default()
                },
            )
        })
        .collect();
    let tol = 1e-5;
    let (atoms, sv) = learn(&train, tol, Continuity::C1, MAX_ATOMS, 7).unwrap();
    assert_eq!(atoms.k as usize, MAX_ATOMS);
    assert!(
        sv.windows(2).all(|w| w[0] >= w[1]),
        "singular values sorted"
    );
    // Unit-norm principal directions, orthogonal to each other (f32-rounded).
    for a in 0..MAX_ATOMS {
        for b in 0..MAX_ATOMS {
            let d: f64 = (0..atoms.coef[a].len())
                .map(|i| atoms.coef[a][i] * atoms.coef[b][i])
                .sum();
            let want = if a == b { 1.0 } else { 0.0 };
            assert!((d - want).abs() < 1e-6, "atoms {a},{b}: {d}");
        }
    }
    // The setup transfer carries them exactly.
    let frames = atoms_frames(&atoms).unwrap();
    let mut buf = vec![0u8; LearnedAtoms::byte_len(MAX_ATOMS)];
    let mut rd = mdlg_wire::setup::SetupReader::new(&mut buf);
    for f in &frames {
        rd.on_frame(f).unwrap();
    }
    let (_, content, data) = rd.data().unwrap();
    assert_eq!(content, SETUP_LEARNED_ATOMS);
    assert_eq!(LearnedAtoms::from_bytes(data).unwrap(), atoms);
    // Forced on an unseen trajectory: the bound holds with the atoms the
    // joint received, and without them the decoder refuses atom blocks.
    let test = generate(
        Kind::Demo,
        &GenParams {
            seed: 3,
            duration: 3.0,
            ..GenParams::default()
        },
    );
    let p = EncoderParams {
        tol,
        ..EncoderParams::default()
    };
    let forced = encode(
        &test,
        &EncoderParams {
            atoms: Some(atoms),
            ..p
        },
    )
    .unwrap();
    let used: usize = forced
        .rows
        .iter()
        .map(|r| {
            member_iter(r.members, forced.start.config.joints)
                .filter(|&j| r.blocks[j].atoms)
                .count()
        })
        .sum();
    let q = play_with(
        &forced.start,
        &forced.rows,
        Some(&LearnedAtoms::from_bytes(data).unwrap()),
        forced.t0,
        test.times(),
    );
    let err = (0..test.joints())
        .flat_map(|j| test.joint(j).iter().zip(&q[j]).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max);
    assert!(err <= tol, "{err:e}");
    let plain = encode(&test, &p).unwrap();
    let setup: u64 = frames
        .iter()
        .map(|f| u64::from(exact_bits(f).total()))
        .sum();
    println!(
        "atom blocks {used}; wire bits plain {}, with atoms {} + setup {setup}",
        wire(&plain),
        wire(&forced)
    );
    if used > 0 {
        let mut dec = mdlg_core::stream::StreamDecoder::new(0.0);
        dec.start(&forced.start);
        let mut segs =
            [mdlg_core::poly::Segment::hold(0.0, 1.0, Default::default(), Continuity::C1); 8];
        let refused = forced.rows.iter().any(|r| dec.row(r, &mut segs).is_err());
        assert!(refused, "atom blocks need the atoms");
    }
    // Kept only where they pay: never more wire bits than without them.
    let kept = encode_with_atoms(&test, &p, &atoms).unwrap();
    let cost = wire(&kept) + if kept.atoms.is_some() { setup } else { 0 };
    assert!(cost <= wire(&plain));
}

#[test]
fn malformed_atoms_are_refused() {
    let mut coef = [[0.0; mdlg_core::stream::ATOM_BUBBLES]; MAX_ATOMS];
    coef[0] = [0.5; mdlg_core::stream::ATOM_BUBBLES];
    let ok = LearnedAtoms {
        tag: 1,
        r: 1,
        k: 1,
        coef,
    };
    let mut b = vec![0u8; LearnedAtoms::byte_len(1)];
    ok.to_bytes(&mut b).unwrap();
    assert_eq!(LearnedAtoms::from_bytes(&b).unwrap(), ok);
    assert!(LearnedAtoms::from_bytes(&b[..b.len() - 1]).is_err());
    let mut nan = b.clone();
    nan[4..8].copy_from_slice(&f32::NAN.to_le_bytes());
    assert!(LearnedAtoms::from_bytes(&nan).is_err());
    let mut zero = b.clone();
    zero[2] = 0;
    assert!(LearnedAtoms::from_bytes(&zero).is_err());
    let mut cont = b;
    cont[1] = 3;
    assert!(LearnedAtoms::from_bytes(&cont).is_err());
}

/// Plays `frames` ([µs], frame) to joint `j` at 1 kHz with a perfect drive;
/// returns each tick's reference position and the errors of refused frames.
fn play_joint(
    j: u8,
    frames: &[(u64, mdlg_wire::FdFrame)],
    ticks: u64,
) -> (Vec<f64>, Vec<joint_sim::RxError>) {
    play_joint_with(j, frames, ticks, None)
}

/// The instant of stream time 0 that the `Start` among `frames` names
/// \[µs\] (frames ending in `trailer` bytes of the secured mode, or 0).
fn start_of(frames: &[(u64, mdlg_wire::FdFrame)], trailer: usize) -> u64 {
    frames
        .iter()
        .find_map(|(_, f)| match mdlg_wire::msg::decode_with(f, trailer) {
            Ok(mdlg_wire::msg::Message::Control {
                cmd: mdlg_wire::msg::Command::Start,
                at_us,
            }) => Some(u64::from(at_us)),
            _ => None,
        })
        .unwrap()
}

/// [`play_joint`] with the joint in the secured mode when `key` is given.
fn play_joint_with(
    j: u8,
    frames: &[(u64, mdlg_wire::FdFrame)],
    ticks: u64,
    key: Option<mdlg_secure::Key>,
) -> (Vec<f64>, Vec<joint_sim::RxError>) {
    let mut ip: joint_sim::Interpreter<16> = joint_sim::Interpreter::new(joint_sim::Config {
        joint: j,
        ..joint_sim::Config::default()
    });
    if let Some(k) = key {
        ip.secure(k, 0);
    }
    let (mut k, mut out, mut errs) = (0, Vec::new(), Vec::new());
    for n in 0..ticks {
        let now = n * 1000;
        while k < frames.len() && frames[k].0 <= now {
            if let Err(e) = ip.on_frame(&frames[k].1, frames[k].0 * 1000) {
                errs.push(e);
            }
            k += 1;
        }
        out.push(ip.tick(now * 1000, None).reference.p);
    }
    (out, errs)
}

/// A joint takes the learned-atoms setup transfer, plays atom blocks exactly
/// as the host decoder does (and within tol at every input sample), refuses
/// a segment frame whose atom blocks it cannot expand yet without losing
/// anything, and refuses a transfer while a stream is loaded.
#[test]
fn the_joint_interpreter_takes_the_setup_transfer_and_plays_atom_blocks() {
    let train: Vec<_> = [1, 2]
        .iter()
        .map(|&seed| {
            let p = GenParams {
                seed,
                duration: 3.0,
                ..GenParams::default()
            };
            generate(Kind::Demo, &p)
        })
        .collect();
    let tol = 1e-5;
    let (atoms, _) = learn(&train, tol, Continuity::C1, MAX_ATOMS, 7).unwrap();
    let gp = GenParams {
        seed: 3,
        duration: 3.0,
        ..GenParams::default()
    };
    let test = generate(Kind::Demo, &gp);
    let enc = encode(
        &test,
        &EncoderParams {
            tol,
            atoms: Some(atoms),
            ..EncoderParams::default()
        },
    )
    .unwrap();
    let used = enc
        .rows
        .iter()
        .flat_map(|r| member_iter(r.members, enc.start.config.joints).map(move |j| r.blocks[j]))
        .filter(|b| b.atoms)
        .count();
    assert!(used > 0, "the forced encoding uses atom blocks");
    let sched = mdlg::recording::FrameTiming::default();
    let frames = mdlg::recording::frames(&enc, &sched).unwrap();
    let of = |id: u16| -> Vec<(u64, mdlg_wire::FdFrame)> {
        frames
            .iter()
            .filter(|(_, f)| f.id() == id)
            .cloned()
            .collect()
    };
    let setup = of(mdlg_wire::setup::ID_SETUP);
    let segs = of(mdlg_wire::msg::ID_SEGMENTS);
    assert_eq!(setup.len(), atoms_frames(&atoms).unwrap().len());
    assert!(
        setup.last().unwrap().0 < segs[0].0,
        "the transfer goes first"
    );
    let start_us = start_of(&frames, 0);
    let ticks = start_us / 1000 + enc.ticks() + 50;
    // Stream time of every tick, in the interpreter's own arithmetic.
    let times: Vec<f64> = (0..ticks)
        .map(|n| ((n * 1_000_000) as f64 - start_us as f64 * 1e3) * 1e-9)
        .collect();
    let first = times.iter().position(|&t| t >= 0.0).unwrap();
    let host = play_with(&enc.start, &enc.rows, Some(&atoms), 0.0, &times[first..]);
    // The segment frames first (as if the transfer were lost), then the
    // transfer, then every segment frame again (the master's resend).
    let mut late: Vec<(u64, mdlg_wire::FdFrame)> = Vec::new();
    late.extend(segs.iter().map(|&(_, f)| (0, f)));
    late.extend(setup.iter().map(|&(_, f)| (0, f)));
    late.extend(segs.iter().map(|&(_, f)| (0, f)));
    late.extend(frames.iter().filter(|(_, f)| {
        f.id() != mdlg_wire::msg::ID_SEGMENTS && f.id() != mdlg_wire::setup::ID_SETUP
    }));
    late.sort_by_key(|&(t, _)| t);
    // The same stream secured, setup transfer included (53-byte chunks).
    let key = mdlg_secure::Key(*b"atoms-test-key!!");
    let secured = mdlg::recording::secured_frames(&enc, &sched, key, 1, [5; 8]).unwrap();
    // Its frames are more (52 bytes of rows each), so its `Start` is later.
    let secured_start_us = start_of(&secured, mdlg_secure::TRAILER);
    let shift = ((secured_start_us - start_us) / 1000) as usize;
    for j in 0..test.joints() as u8 {
        let (played, errs) = play_joint(j, &frames, ticks);
        assert!(errs.is_empty(), "joint {j}: {errs:?}");
        let (sealed, errs) = play_joint_with(j, &secured, ticks + shift as u64, Some(key));
        assert!(errs.is_empty(), "joint {j} secured: {errs:?}");
        let same = sealed[first + shift..] == played[first..];
        assert!(
            same,
            "joint {j}: the secured stream plays the same from its start"
        );
        let end = enc.ticks() as f64 * enc.start.config.tick();
        for (i, &t) in times[first..].iter().enumerate() {
            if t <= end {
                let (a, b) = (played[first + i], host[usize::from(j)][i]);
                assert!((a - b).abs() <= 1e-12, "joint {j} at {t}: {a} vs {b}");
            }
        }
        for (i, &t) in test.times().iter().enumerate() {
            let k = first + (t * 1e3).round() as usize;
            let e = (played[k] - test.joint(usize::from(j))[i]).abs();
            assert!(e <= tol, "joint {j} sample {i}: {e:e}");
        }
        let (again, errs) = play_joint(j, &late, ticks);
        assert!(
            errs.iter().any(|e| matches!(
                e,
                joint_sim::RxError::Decode(mdlg_wire::msg::DecodeError::Stream(
                    mdlg_core::stream::StreamError::NoAtoms(Some(7))
                ))
            )),
            "joint {j}: a frame with atom blocks before the transfer is refused: {errs:?}"
        );
        // From stream time 0 on (before it the late joint already holds
        // the start position, the other one nothing yet).
        let diff = again[first..]
            .iter()
            .zip(&played[first..])
            .position(|(a, b)| a != b);
        assert!(
            diff.is_none(),
            "joint {j}: nothing lost after the resend; first difference at tick {diff:?} of {}; {errs:?}",
            played.len()
        );
    }
    // While a stream that uses them is loaded, other atoms are refused; a
    // repetition of the same transfer is harmless.
    let mut ip: joint_sim::Interpreter<16> = joint_sim::Interpreter::new(Default::default());
    for (_, f) in setup.iter().chain(&segs[..1]) {
        ip.on_frame(f, 0).unwrap();
    }
    assert_eq!(ip.atoms(), Some(&atoms));
    for (_, f) in &setup {
        ip.on_frame(f, 0).unwrap();
    }
    let other = LearnedAtoms { tag: 8, ..atoms };
    let mut res = Vec::new();
    for f in atoms_frames(&other).unwrap() {
        res.push(ip.on_frame(&f, 0));
    }
    assert!(
        matches!(res.last(), Some(Err(joint_sim::RxError::Busy))),
        "{res:?}"
    );
    assert_eq!(ip.atoms(), Some(&atoms));
}
