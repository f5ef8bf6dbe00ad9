//! Any text through the candump line reader: a frame or a typed error.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(s) = std::str::from_utf8(data) {
        for line in s.lines() {
            let _ = mdlg_wire::candump::parse_line(line);
        }
    }
});
