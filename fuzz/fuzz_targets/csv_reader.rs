//! Any bytes through the trajectory CSV reader: a trajectory or a typed error.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = mdlg_core::read_csv(data);
});
