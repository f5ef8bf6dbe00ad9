//! A 60 s `mdlg gen ptp` file at 1e-5 rad: some of its profile blocks run
//! a long no-jerk phase after switches placed to 1/8192 tick, whose
//! acceleration error grows past tol over it; the encoder then codes that
//! phase as a polynomial block between profile blocks (a profile stream
//! may carry both), and the stream is still a jerk-profile one. (The 20 s
//! file of seed 1 needed them until the block fits' far look-ahead was
//! thinned, 2026-12-24.)

use mdlg::gen::{generate, GenParams, Kind};
use mdlg_core::encoder::{encode_parallel, play, EncoderParams};
use mdlg_core::poly::Continuity;
use mdlg_core::stream::member_iter;

#[test]
fn long_no_jerk_phases_are_polynomial_blocks_in_a_profile_stream() {
    let traj = generate(
        Kind::Ptp,
        &GenParams {
            seed: 1,
            duration: 60.0,
            ..Default::default()
        },
    );
    let tol = 1e-5;
    let p = EncoderParams {
        tol,
        ..Default::default()
    };
    let enc = encode_parallel(&traj, &p, 2).unwrap();
    let cfg = enc.start.config;
    assert!(cfg.profiles, "no jerk-profile stream");
    assert_eq!(cfg.cont, Continuity::C2);
    let blocks: Vec<_> = enc
        .rows
        .iter()
        .flat_map(|r| member_iter(r.members, cfg.joints).map(move |j| r.blocks[j]))
        .collect();
    let poly = blocks.iter().filter(|b| b.profile.is_none()).count();
    assert!(poly > 0, "no polynomial block");
    assert!(
        poly * 4 < blocks.len(),
        "{poly} of {} blocks polynomial",
        blocks.len()
    );
    // Every sample, as the joints play the stream.
    let r = play(&enc.start, &enc.rows, enc.t0, traj.times());
    for (j, rj) in r.iter().enumerate() {
        let e = traj
            .joint(j)
            .iter()
            .zip(rj)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(e <= tol, "joint {j}: {e:e} > {tol:e}");
    }
}
