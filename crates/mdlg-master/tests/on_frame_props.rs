//! `Master::on_frame` on arbitrary identifiers and bytes: never a panic, and
//! a refused frame changes nothing the master does afterwards (two masters
//! built alike, one fed the frame, hand out the same frames and events).

use mdlg_core::encoder::{Effort, EncoderParams};
use mdlg_core::Trajectory;
use mdlg_master::{Master, MasterConfig};
use mdlg_wire::FdFrame;
use proptest::prelude::*;

fn master() -> Master {
    let t: Vec<f64> = (0..=400).map(|k| k as f64 * 1e-3).collect();
    let q = (0..3)
        .map(|j| {
            t.iter()
                .map(|&t| 0.1 * (j as f64 + 1.0) * (1.0 - (7.0 * t).cos()))
                .collect()
        })
        .collect();
    let traj = Trajectory::new(t, q).unwrap();
    let mut m = Master::new(MasterConfig::default(), 3).unwrap();
    let p = EncoderParams {
        effort: Effort::Fast,
        ..EncoderParams::default()
    };
    m.play(&traj, &p, 50_000_000).unwrap();
    m
}

/// Everything the master hands out from `from` to `to`, tick by tick.
fn trace(m: &mut Master, from: u64, to: u64) -> Vec<String> {
    let mut out = Vec::new();
    for now in (from..=to).step_by(1_000_000) {
        m.handle_timeout(now);
        while let Some(tx) = m.poll_transmit(now) {
            out.push(format!("{now} {:?}", tx));
        }
        while let Some(e) = m.poll_event() {
            out.push(format!("{now} {e:?}"));
        }
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]
    #[test]
    fn arbitrary_frames_never_panic_and_refused_ones_change_nothing(
        id in prop_oneof![0u16..0x800, 0x200u16..0x210],
        data in proptest::collection::vec(any::<u8>(), 0..=64),
        at in 0u64..200_000_000,
    ) {
        let Ok(f) = FdFrame::padded(id, &data) else { return Ok(()) };
        let (mut a, mut b) = (master(), master());
        let pre_a = trace(&mut a, 0, at);
        let pre_b = trace(&mut b, 0, at);
        prop_assert_eq!(&pre_a, &pre_b);
        let before = *a.stats();
        if a.on_frame(at, &f).is_err() {
            // Counted, and nothing else: the same future as a master that never saw it.
            prop_assert_ne!(*a.stats(), before);
            prop_assert_eq!(a.acknowledged(), b.acknowledged());
            prop_assert_eq!(trace(&mut a, at + 1, at + 300_000_000), trace(&mut b, at + 1, at + 300_000_000));
        }
    }
}
