//! Any identifier and payload through the message decoder and a joint
//! interpreter (after a real stream prefix): no panic, no NaN reference.
#![no_main]
use libfuzzer_sys::fuzz_target;
use mdlg_wire::FdFrame;

const LOG: &str = include_str!("../../assets/frames/pvt5.log");

fuzz_target!(|data: &[u8]| {
    if data.len() < 3 {
        return;
    }
    let id = u16::from_le_bytes([data[0], data[1]]) & 0x7FF;
    let prefix = usize::from(data[2]) % 8;
    let mut ip: joint_sim::Interpreter<16> = joint_sim::Interpreter::new(Default::default());
    for line in LOG.lines().take(prefix) {
        if let Ok((t, _, f)) = mdlg_wire::candump::parse_line(line) {
            let _ = ip.on_frame(&f, t * 1000);
        }
    }
    if let Ok(f) = FdFrame::padded(id, &data[3..data.len().min(67)]) {
        let _ = mdlg_wire::msg::decode(&f);
        let _ = ip.on_frame(&f, 5_000_000);
        let t = ip.tick(20_000_000, None);
        assert!(t.reference.p.is_finite() && t.reference.v.is_finite() && t.reference.a.is_finite());
    }
});
