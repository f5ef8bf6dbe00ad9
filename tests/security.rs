//! The secured mode against attackers on the bus (`bus_sim::attack`), the
//! matrix of issue 20: with `secure`, no forged or replayed frame is taken
//! over more than 100,000 attempts in all and the tool path is the one
//! without attack; without it, the same attacks take effect.

use arm_sim::{Chain, Circle};
use bus_sim::AttackKind;
use mdlg::experiment::{self, Method, MethodReport, Setup};

fn run(secure: bool, attacks: &[AttackKind]) -> MethodReport {
    let circle = Circle {
        radius: 0.3,
        duration: 8.0,
        ..Circle::default()
    };
    let setup = Setup {
        secure,
        attacks: attacks.to_vec(),
        ..Setup::circle("40-255", Chain::irb4600_40_255(), circle, 1e-6, 5).unwrap()
    };
    experiment::run(&setup, Method::Mdlg).unwrap().report
}

#[test]
fn secured_joints_take_no_attacker_frame_and_keep_their_path() {
    let calm = run(true, &[]);
    assert!(calm.secure);
    assert_eq!((calm.stops, calm.auth_rejected), (0, 0), "{calm:?}");
    let plain = run(false, &[]);
    // The secured mode changes the bus traffic, not the motion.
    assert!(
        (calm.tcp_err_max_mm - plain.tcp_err_max_mm).abs() < 1e-4,
        "{calm:?} {plain:?}"
    );
    let mut attempts = 0;
    let mut cases: Vec<Vec<AttackKind>> = AttackKind::ALL.iter().map(|&k| vec![k]).collect();
    cases.push(AttackKind::ALL.to_vec());
    for attacks in cases {
        let r = run(true, &attacks);
        assert_eq!(
            r.attack,
            attacks
                .iter()
                .map(|k| k.name())
                .collect::<Vec<_>>()
                .join(",")
        );
        assert_eq!(r.forged_accepted, 0, "{r:?}");
        assert_eq!(r.replayed_accepted, 0, "{r:?}");
        // Every attacker frame reaches six joints and the master; those the
        // joints refused are counted (a frame of an identifier no node
        // secures, such as a random one, is refused all the same).
        assert!(r.auth_rejected >= 6 * r.attack_frames, "{r:?}");
        // The path as without attack: no stop, no jump, the same tool error.
        // What authentication cannot stop is bus time: frames that win
        // arbitration at a sync's instant delay it (all joints alike, so
        // they stay together on the path, while their clock runs up to
        // ~100 µs behind the master's); as the delays vary the clocks
        // correct, the references by v·Δt: steps of tens of µrad, against
        // ≤ 1 µrad without attack and a millimetre-scale jump from a taken
        // forgery.
        assert_eq!(r.stops, 0, "{r:?}");
        assert_eq!(r.segments_lost, 0, "{r:?}");
        assert!(r.clock_err_max_us < 200.0, "{r:?}");
        assert!(r.max_ref_step_rad <= 5e-5, "{r:?}");
        assert!(
            (r.tcp_err_max_mm - calm.tcp_err_max_mm).abs() < 1e-3,
            "{r:?}"
        );
        attempts += r.attack_frames;
    }
    assert!(attempts >= 100_000, "{attempts} attempts");
}

#[test]
fn without_the_secured_mode_every_attack_takes_effect() {
    let calm = run(false, &[]);
    for k in AttackKind::ALL {
        let r = run(false, &[k]);
        assert!(!r.secure);
        let taken = r.forged_accepted + r.replayed_accepted;
        assert!(taken > 0, "{k:?}: {r:?}");
        // What it does: the joints stop (a forged halt, an emergency stop, a
        // corrupt stream) or the tool leaves the path.
        assert!(
            r.stops > 0 || r.tcp_err_max_mm > 100.0 * calm.tcp_err_max_mm,
            "{k:?}: {r:?}"
        );
    }
}
