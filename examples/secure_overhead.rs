//! What the secured mode costs on the wire: every frame ends in an 8-byte
//! trailer (16-bit freshness, 48-bit MAC) inside its payload, so fixed-size
//! messages grow to the next CAN-FD length and segment frames carry 52
//! bytes of rows instead of 60. Prints, for the paper's PVT5 stream
//! (encoded as `assets/frames/pvt5.log` is) and for each fixed message,
//! frames, payload bytes and exact wire bits at 1 / 5 Mbit/s, plain and
//! secured. The circle's totals come from
//! `cargo run --release --bin circle -- --json --no-files --method mdlg [--secure]`.
//!
//! `cargo run --release --example secure_overhead`

use mdlg_core::encoder::encode;
use mdlg_core::read_csv_file;
use mdlg_secure::{Key, Secure, TRAILER};
use mdlg_wire::msg::{self, Command, Fault, Message, Status};
use mdlg_wire::timing::exact_bits;
use mdlg_wire::FdFrame;

fn tally(frames: &[FdFrame]) -> (usize, usize, u64) {
    let bytes = frames.iter().map(|f| f.data().len()).sum();
    let bits = frames
        .iter()
        .map(|f| u64::from(exact_bits(f).total()))
        .sum();
    (frames.len(), bytes, bits)
}

fn main() -> anyhow::Result<()> {
    let tr = read_csv_file(mdlg::asset("paper/PVT5.csv"))?;
    let enc = encode(&tr, &mdlg::recording::PVT5_PARAMS)?;
    // Sealed as a master sends them (the MAC's bits change the stuffing).
    let mut sec = Secure::new(Key([7; 16]), 0);
    sec.announce(1, [1; 8])?;
    let mut plain = Vec::new();
    msg::pack_stream(&enc.start, &enc.rows, |f| plain.push(f))?;
    let mut secured = Vec::new();
    msg::pack_stream_with_trailer(&enc.start, &enc.rows, TRAILER, |f| secured.push(f))?;
    let secured: Vec<FdFrame> = secured
        .iter()
        .map(|f| sec.seal(f))
        .collect::<Result<_, _>>()?;
    println!("PVT5 segment stream ({} rows):", enc.rows.len());
    for (name, fr) in [("plain", &plain), ("secured", &secured)] {
        let (n, b, w) = tally(fr);
        println!("  {name:8} {n} frames, {b} payload bytes, {w} wire bits");
    }
    let status = Message::Status(Status {
        joint: 1,
        fault: Fault::None,
        buffer: 3,
        next_seq: 2,
        started: true,
        ended: false,
        position_urad: 123_456,
        following_error_nrad: -789,
        auth_rejected: 0,
    });
    let fixed = [
        ("emergency stop", Message::EmergencyStop { source: 0 }),
        (
            "control",
            Message::Control {
                cmd: Command::Start,
                at_us: 100_000,
            },
        ),
        (
            "time sync",
            Message::TimeSync {
                seq: 1,
                time_ns: 1_000_000_000,
            },
        ),
        ("status", status),
    ];
    println!("fixed messages (plain → secured):");
    for (name, m) in fixed {
        let p = msg::encode(&m)?;
        let s = sec.seal(&msg::encode_with(&m, TRAILER)?)?;
        println!(
            "  {name:15} {} → {} bytes, {} → {} wire bits",
            p.data().len(),
            s.data().len(),
            exact_bits(&p).total(),
            exact_bits(&s).total()
        );
    }
    let ann = Secure::new(Key([7; 16]), 0).announce(1, [1; 8])?;
    println!(
        "  session announcement: {} bytes, {} wire bits (three per session)",
        ann.data().len(),
        exact_bits(&ann).total()
    );
    Ok(())
}
