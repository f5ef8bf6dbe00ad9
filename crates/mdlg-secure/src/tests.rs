extern crate std;
use std::vec::Vec;

use super::*;

const KEY: Key = Key(*b"provisioned-key!");

/// A master and a joint with one session open.
fn pair() -> (Secure, Secure) {
    let mut m = Secure::new(KEY, 0);
    let mut j = Secure::new(KEY, 0);
    let a = m.announce(1, *b"noncenon").unwrap();
    assert_eq!(j.open(&a), Ok(Opened::Session(1)));
    (m, j)
}

fn control(byte: u8) -> FdFrame {
    FdFrame::new(0x010, &[4, 0, 0, 0, byte, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]).unwrap()
}

#[test]
fn sealed_frames_open_once_in_order_with_losses() {
    let (mut m, mut j) = pair();
    let frames: Vec<FdFrame> = (0..200)
        .map(|k| m.seal(&control(k as u8)).unwrap())
        .collect();
    for (k, f) in frames.iter().enumerate() {
        // The message bytes are kept; only the trailer is written.
        assert_eq!(&f.data()[..8], &control(k as u8).data()[..8]);
        if k % 3 == 0 {
            continue; // lost
        }
        assert_eq!(j.open(f), Ok(Opened::Frame), "frame {k}");
        // A second delivery, and every earlier frame, is refused.
        assert_eq!(j.open(f), Err(AuthError::BadMac));
        assert_eq!(j.open(&frames[k / 2]), Err(AuthError::BadMac));
    }
    assert_eq!(j.stats().accepted, 1 + 133);
}

#[test]
fn every_bit_flip_and_a_moved_identifier_are_refused() {
    let (mut m, j) = pair();
    let f = m.seal(&control(7)).unwrap();
    for bit in 0..f.data().len() * 8 {
        let mut d = [0u8; 16];
        d.copy_from_slice(f.data());
        d[bit / 8] ^= 1 << (bit % 8);
        let mut jj = j.clone();
        assert!(
            jj.open(&FdFrame::new(0x010, &d).unwrap()).is_err(),
            "bit {bit}"
        );
    }
    let mut jj = j.clone();
    let moved = FdFrame::new(0x020, f.data()).unwrap();
    assert_eq!(jj.open(&moved), Err(AuthError::BadMac));
    // The original still opens: the refusals changed nothing.
    let mut jj = j.clone();
    assert_eq!(jj.open(&f), Ok(Opened::Frame));
}

#[test]
fn counters_are_per_identifier_so_priority_reordering_is_accepted() {
    let (mut m, mut j) = pair();
    let seg = m.seal(&FdFrame::new(0x100, &[0u8; 16]).unwrap()).unwrap();
    let ctl = m.seal(&control(1)).unwrap();
    // The control frame wins arbitration and arrives first.
    assert_eq!(j.open(&ctl), Ok(Opened::Frame));
    assert_eq!(j.open(&seg), Ok(Opened::Frame));
}

#[test]
fn the_counter_is_rebuilt_across_its_16_bit_wrap() {
    let (mut m, mut j) = pair();
    for k in 0..70_000u32 {
        let f = m.seal(&control(k as u8)).unwrap();
        // Every 1,000th frame arrives: gaps far below the 65,535 window.
        if k % 1000 == 999 {
            assert_eq!(j.open(&f), Ok(Opened::Frame), "frame {k}");
        }
    }
    assert_eq!(j.stats().rejected, 0);
}

#[test]
fn frames_of_another_session_or_key_or_before_a_session_are_refused() {
    let (mut m, mut j) = pair();
    let old = m.seal(&control(1)).unwrap();
    let mut fresh = Secure::new(KEY, 0);
    assert_eq!(fresh.open(&old), Err(AuthError::NoSession));
    // A new session: frames of the last one fail, even unseen ones.
    let unseen = m.seal(&control(2)).unwrap();
    let a2 = m.announce(2, *b"othernon").unwrap();
    assert_eq!(j.open(&a2), Ok(Opened::Session(2)));
    assert_eq!(j.open(&unseen), Err(AuthError::BadMac));
    assert_eq!(j.open(&old), Err(AuthError::BadMac));
    // The old announcement is stale now.
    let mut m1 = Secure::new(KEY, 0);
    let a1 = m1.announce(1, *b"noncenon").unwrap();
    assert!(matches!(
        j.open(&a1),
        Err(AuthError::StaleSession { last: 2, found: 1 })
    ));
    // A repetition of the open session's own announcement changes nothing.
    assert_eq!(j.open(&a2), Ok(Opened::Repeat));
    assert_eq!(j.session(), Some(2));
    // A joint that kept its floor across a reboot refuses it too.
    let mut rebooted = Secure::new(KEY, j.floor());
    assert!(matches!(
        rebooted.open(&a2),
        Err(AuthError::StaleSession { .. })
    ));
    // Another arm's key: its announcement does not open a session here.
    let mut other = Secure::new(Key(*b"another arm key!"), 0);
    let a3 = other.announce(3, *b"noncenon").unwrap();
    assert_eq!(j.open(&a3), Err(AuthError::BadMac));
    let f3 = other.seal(&control(3)).unwrap();
    assert_eq!(j.open(&f3), Err(AuthError::BadMac));
    assert_eq!(j.session(), Some(2));
}

#[test]
fn malformed_frames_get_errors() {
    let (mut m, mut j) = pair();
    assert_eq!(
        m.seal(&FdFrame::new(0x010, &[0u8; 4]).unwrap()),
        Err(AuthError::Short(4))
    );
    assert_eq!(
        m.seal(&FdFrame::new(0x555, &[0u8; 16]).unwrap()),
        Err(AuthError::UnknownId(0x555))
    );
    assert_eq!(
        j.open(&FdFrame::new(0x555, &[0u8; 16]).unwrap()),
        Err(AuthError::UnknownId(0x555))
    );
    assert_eq!(
        j.open(&FdFrame::new(0x010, &[0u8; 7]).unwrap()),
        Err(AuthError::Short(7))
    );
    assert_eq!(
        j.open(&FdFrame::new(ID_SESSION, &[0u8; 16]).unwrap()),
        Err(AuthError::BadMac)
    );
    assert_eq!(j.stats().rejected, 3);
    let mut none = Secure::new(KEY, 0);
    assert_eq!(none.seal(&control(0)), Err(AuthError::NoSession));
    assert!(matches!(
        none.announce(0, [0; 8]),
        Err(AuthError::StaleSession { .. })
    ));
}

/// RFC 4493's AES-CMAC example 2 (16-byte message): the MAC is the
/// standard one, not a variant.
#[test]
fn cmac_matches_rfc_4493() {
    let key = [
        0x2b, 0x7e, 0x15, 0x16, 0x28, 0xae, 0xd2, 0xa6, 0xab, 0xf7, 0x15, 0x88, 0x09, 0xcf, 0x4f,
        0x3c,
    ];
    let msg = [
        0x6b, 0xc1, 0xbe, 0xe2, 0x2e, 0x40, 0x9f, 0x96, 0xe9, 0x3d, 0x7e, 0x11, 0x73, 0x93, 0x17,
        0x2a,
    ];
    let mut m = cmac(&key);
    m.update(&msg);
    let t: [u8; 16] = m.finalize().into_bytes().into();
    assert_eq!(
        t,
        [
            0x07, 0x0a, 0x16, 0xb4, 0x6b, 0x4d, 0x41, 0x44, 0xf7, 0x9b, 0xdd, 0x9d, 0xd0, 0x4a,
            0x28, 0x7c
        ]
    );
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(20_000))]

    /// Any frame a node without the key can make (any identifier, valid
    /// length, bytes) is refused without a panic, and refusing it changes
    /// nothing: the session's next real frame still opens.
    #[test]
    fn no_frame_without_the_key_opens(id in 0u16..0x800, dlc in 0usize..16, bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 64)) {
        let (mut m, mut j) = pair();
        let len = usize::from(mdlg_wire::frame::DLC_LEN[dlc]);
        let f = FdFrame::new(id, &bytes[..len]).unwrap();
        proptest::prop_assert!(j.open(&f).is_err());
        let real = m.seal(&control(1)).unwrap();
        proptest::prop_assert_eq!(j.open(&real), Ok(Opened::Frame));
    }

    /// A sealed frame with any one byte changed is refused.
    #[test]
    fn a_changed_byte_is_refused(k in 0usize..16, x in 1u8..=255) {
        let (mut m, mut j) = pair();
        let f = m.seal(&control(9)).unwrap();
        let mut d = [0u8; 16];
        d.copy_from_slice(f.data());
        d[k] ^= x;
        proptest::prop_assert!(j.open(&FdFrame::new(0x010, &d).unwrap()).is_err());
    }
}
