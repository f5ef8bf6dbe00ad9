//! Arbitrary setup-transfer frames (descriptor and chunks, any bytes, any
//! order) through the no_std reassembler: no panic, and a transfer reported
//! complete has exactly the announced length.
#![no_main]
use libfuzzer_sys::fuzz_target;
use mdlg_wire::setup::{Progress, SetupReader, ID_SETUP};
use mdlg_wire::FdFrame;

fuzz_target!(|data: &[u8]| {
    let mut buf = [0u8; 1024];
    let mut rd = SetupReader::new(&mut buf);
    let mut rest = data;
    while let Some((&n, tail)) = rest.split_first() {
        let n = usize::from(n % 65).min(tail.len());
        let (payload, next) = tail.split_at(n);
        rest = next;
        if let Ok(f) = FdFrame::padded(ID_SETUP, payload) {
            if let Ok(Progress::Complete { len, .. }) = rd.on_frame(&f) {
                assert_eq!(rd.data().map(|d| d.2.len()), Some(len));
            }
        }
    }
});
