//! Learned atoms: learned with faer's SVD, sent as a setup transfer, used by
//! the encoder only where they take fewer bits, and the bound holds on what
//! the joint-side decoder rebuilds with them.

use mdlg::atoms::{atoms_frames, encode_with_atoms, learn, SETUP_LEARNED_ATOMS};
use mdlg::core::encoder::{encode, play_with, EncoderParams};
use mdlg::core::poly::Continuity;
use mdlg::core::stream::{member_iter, LearnedAtoms, MAX_ATOMS};
use mdlg::gen::{generate, GenParams, Kind};
use mdlg_wire::timing::exact_bits;

fn wire(e: &mdlg::core::encoder::Encoded) -> u64 {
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
        let mut dec = mdlg::core::stream::StreamDecoder::new(0.0);
        dec.start(&forced.start);
        let mut segs =
            [mdlg::core::poly::Segment::hold(0.0, 1.0, Default::default(), Continuity::C1); 8];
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
    let mut coef = [[0.0; mdlg::core::poly::MAX_BUBBLES]; MAX_ATOMS];
    coef[0] = [0.5; mdlg::core::poly::MAX_BUBBLES];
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
