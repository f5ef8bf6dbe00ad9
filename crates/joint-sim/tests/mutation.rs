//! 100,000 mutated inputs each for the frame decoder (through the joint
//! interpreter), the candump log reader and the trajectory CSV reader: every
//! case returns a value or a typed error, never panics; a refused frame
//! leaves everything accepted before it in place; no reference is ever NaN.
//! Seeded (xorshift) so a failure names its case.

use joint_sim::{Config, Feedback, Interpreter};
use mdlg_wire::candump::parse_line;
use mdlg_wire::frame::DLC_LEN;
use mdlg_wire::FdFrame;

const LOG: &str = include_str!("../../../assets/frames/pvt5.log");
const CSV: &str = include_str!("../../../assets/paper/PVT5.csv");
const CASES: u64 = 100_000;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// `f` mutated (its bytes by [`mutate_bytes`], one time in eight its
/// identifier too), if still a valid frame.
fn mutated(rng: &mut Rng, f: &FdFrame) -> Option<FdFrame> {
    let mut d = f.data().to_vec();
    mutate_bytes(rng, &mut d);
    let id = if rng.below(8) == 0 {
        (rng.next() & 0x7FF) as u16
    } else {
        f.id()
    };
    FdFrame::new(id, &d).ok()
}

fn frames() -> Vec<(u64, FdFrame)> {
    frames_of(LOG)
}

fn frames_of(log: &str) -> Vec<(u64, FdFrame)> {
    log.lines()
        .map(|l| {
            let (t, _, f) = parse_line(l).unwrap();
            (t * 1000, f)
        })
        .collect()
}

fn mutate_bytes(rng: &mut Rng, d: &mut Vec<u8>) {
    match rng.below(4) {
        0 => {
            // Flip 1–3 bits.
            for _ in 0..1 + rng.below(3) {
                if !d.is_empty() {
                    let i = rng.below(d.len());
                    d[i] ^= 1 << rng.below(8);
                }
            }
        }
        1 => {
            // Another valid length (truncate or zero-extend).
            let len = usize::from(DLC_LEN[rng.below(16)]);
            d.resize(len, 0);
        }
        2 => {
            // Random bytes over a span.
            if !d.is_empty() {
                let a = rng.below(d.len());
                for b in d.iter_mut().skip(a).take(1 + rng.below(8)) {
                    *b = rng.next() as u8;
                }
            }
        }
        _ => {
            // A byte from elsewhere.
            if d.len() > 1 {
                let (a, b) = (rng.below(d.len()), rng.below(d.len()));
                d[a] = d[b];
            }
        }
    }
}

#[test]
fn mutated_frames_never_panic_and_lose_nothing_accepted() {
    let fr = frames();
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut refused = 0u64;
    for case in 0..CASES {
        // A fresh joint, fed a prefix of the real stream.
        let mut ip: Interpreter<16> = Interpreter::new(Config {
            joint: (case % 6) as u8,
            ..Config::default()
        });
        let cut = rng.below(fr.len());
        for (t, f) in &fr[..cut] {
            let _ = ip.on_frame(f, *t);
        }
        let before = (ip.queued(), ip.next_seq());
        let (t, f) = fr[rng.below(fr.len())];
        let Some(m) = mutated(&mut rng, &f) else {
            continue;
        };
        match ip.on_frame(&m, t) {
            Ok(()) => {}
            Err(_) => {
                refused += 1;
                assert_eq!(
                    (ip.queued(), ip.next_seq()),
                    before,
                    "case {case}: a refused frame changed the state"
                );
            }
        }
        let tick = ip.tick(t + 1_000_000, Some(Feedback::default()));
        assert!(
            tick.reference.p.is_finite()
                && tick.reference.v.is_finite()
                && tick.reference.a.is_finite(),
            "case {case}"
        );
    }
    assert!(
        refused > CASES / 10,
        "the mutations should be refused often ({refused})"
    );
}

const SECURED: &str = include_str!("../../../assets/frames/pvt5-secured.log");

/// The secured recording's frames, mutated the same ways, to joints holding
/// its key: every mutation is refused before it is parsed (the MAC covers
/// every byte, the identifier and the length), nothing changes, and the
/// unmutated frame is then still taken. 20,000 cases (each costs AES).
#[test]
fn mutated_secured_frames_are_all_refused_and_change_nothing() {
    let fr = frames_of(SECURED);
    let mut rng = Rng(0xD1B5_4A32_D192_ED03);
    let mut tried = 0u64;
    for case in 0..20_000u64 {
        let mut ip: Interpreter<16> = Interpreter::new(Config {
            joint: (case % 6) as u8,
            ..Config::default()
        });
        ip.secure(joint_sim::checksum::RECORDING_KEY, 0);
        // The announcement and a prefix of the stream.
        let cut = 1 + rng.below(fr.len() - 1);
        for (t, f) in &fr[..cut] {
            ip.on_frame(f, *t).unwrap();
        }
        let before = (
            ip.queued(),
            ip.next_seq(),
            ip.auth_stats().unwrap().accepted,
        );
        let (t, f) = fr[cut];
        let Some(m) = mutated(&mut rng, &f) else {
            continue;
        };
        if m == f {
            continue;
        }
        tried += 1;
        assert!(
            matches!(ip.on_frame(&m, t), Err(joint_sim::RxError::Auth(_))),
            "case {case}: a mutated secured frame was not refused by authentication"
        );
        assert_eq!(
            (
                ip.queued(),
                ip.next_seq(),
                ip.auth_stats().unwrap().accepted
            ),
            before,
            "case {case}"
        );
        ip.on_frame(&f, t)
            .unwrap_or_else(|e| panic!("case {case}: the real frame after it: {e}"));
    }
    assert!(tried > 15_000, "{tried}");
}

fn mutate_text(rng: &mut Rng, s: &str) -> String {
    let mut c: Vec<char> = s.chars().collect();
    for _ in 0..1 + rng.below(3) {
        let pool = [
            '0', '9', 'A', 'F', 'x', '#', '.', ' ', '(', ')', '-', ',', 'e', '\n', '\u{00e9}',
            '\t', 'N', 'a', 'n', '1',
        ];
        match rng.below(3) {
            0 if !c.is_empty() => {
                let i = rng.below(c.len());
                c.remove(i);
            }
            1 => {
                let i = rng.below(c.len() + 1);
                c.insert(i, pool[rng.below(pool.len())]);
            }
            _ if !c.is_empty() => {
                let i = rng.below(c.len());
                c[i] = pool[rng.below(pool.len())];
            }
            _ => {}
        }
    }
    c.into_iter().collect()
}

#[test]
fn mutated_candump_lines_never_panic() {
    let lines: Vec<&str> = LOG.lines().collect();
    let mut rng = Rng(0x2545_F491_4F6C_DD1D);
    let mut ok = 0u64;
    for _ in 0..CASES {
        let pick = rng.below(lines.len());
        let l = mutate_text(&mut rng, lines[pick]);
        if parse_line(&l).is_ok() {
            ok += 1;
        }
    }
    assert!(ok < CASES, "some mutations must be refused");
}

#[test]
fn mutated_csv_never_panics() {
    // The header and the first 12 samples, mutated.
    let head: String = CSV.lines().take(13).collect::<Vec<_>>().join("\n");
    let mut rng = Rng(0xD1B5_4A32_D192_ED03);
    let mut refused = 0u64;
    for _ in 0..CASES {
        let text = mutate_text(&mut rng, &head);
        if mdlg_core::read_csv(text.as_bytes()).is_err() {
            refused += 1;
        }
    }
    assert!(refused > CASES / 4, "{refused}");
}

/// A learned-atoms setup transfer with one mutated frame in it (then the
/// rest of the transfer): never a panic, and the joint ends up holding the
/// true alphabet or none, never a corrupted one (the CRC-32 and the strict
/// parse stand between the bus and the atoms).
#[test]
fn mutated_setup_transfers_never_install_wrong_atoms() {
    use mdlg_core::stream::ATOM_BUBBLES as MAX_BUBBLES;
    use mdlg_core::stream::{LearnedAtoms, MAX_ATOMS, SETUP_LEARNED_ATOMS};
    let mut coef = [[0.0; MAX_BUBBLES]; MAX_ATOMS];
    for (m, a) in coef.iter_mut().enumerate() {
        for (i, v) in a.iter_mut().enumerate() {
            *v = f64::from(((m * 31 + i * 7) % 17) as f32 / 16.0 - 0.5);
        }
    }
    let atoms = LearnedAtoms {
        tag: 3,
        r: 1,
        k: MAX_ATOMS as u8,
        coef,
    };
    let mut bytes = [0u8; LearnedAtoms::MAX_BYTES];
    let n = atoms.to_bytes(&mut bytes).unwrap();
    let mut setup = Vec::new();
    mdlg_wire::setup::pack_setup(1, SETUP_LEARNED_ATOMS, &bytes[..n], |f| setup.push(f)).unwrap();
    assert!(setup.len() >= 4, "descriptor and chunks");
    let mut rng = Rng(0x2545_F491_4F6C_DD1D);
    let (mut kept, mut lost) = (0u32, 0u32);
    for case in 0..20_000u64 {
        let mut ip: Interpreter<4> = Interpreter::new(Config::default());
        let at = rng.below(setup.len());
        for f in &setup[..at] {
            ip.on_frame(f, 0).unwrap();
        }
        let mut d = setup[at].data().to_vec();
        mutate_bytes(&mut rng, &mut d);
        if let Ok(m) = FdFrame::new(setup[at].id(), &d) {
            let _ = ip.on_frame(&m, 0);
        }
        for f in &setup[at + 1..] {
            let _ = ip.on_frame(f, 0);
        }
        match ip.atoms() {
            Some(a) => {
                assert_eq!(a, &atoms, "case {case}: corrupted atoms installed");
                kept += 1;
            }
            None => lost += 1,
        }
    }
    assert!(kept > 0 && lost > 0, "kept {kept}, lost {lost}");
}
