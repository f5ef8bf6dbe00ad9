//! Frames and metrics out: a candump log and MCAP channels.
//!
//! The candump log holds every frame received on the bus (error frames are
//! not written: candump only shows them with error reporting enabled).
//! MCAP gets two JSON channels, each with a JSON Schema so Foxglove plots
//! them: `/bus/frames` (one message per frame attempt) and `/bus/load`
//! (one per load bucket).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::io::{Seek, Write};

use mdlg_wire::candump::write_line;

use crate::bus::Bus;
use crate::config::Phy;

/// Writes the received frames of `bus` as a candump log (`(sec.usec) iface
/// ID##1DATA` for CAN FD, `ID#DATA` for classical CAN), stamped with their
/// end-of-frame instant. Needs [`crate::BusConfig::record`].
pub fn write_candump(bus: &Bus, iface: &str, out: &mut impl Write) -> std::io::Result<()> {
    let mut line = String::with_capacity(160);
    for r in bus.records().iter().filter(|r| r.ok) {
        line.clear();
        let t_us = r.end_ns / 1000;
        match bus.phy() {
            Phy::Fd { .. } => {
                write_line(&mut line, t_us, iface, &r.frame).map_err(std::io::Error::other)?
            }
            Phy::Classic { .. } => {
                let _ = write!(
                    line,
                    "({}.{:06}) {} {:03X}#",
                    t_us / 1_000_000,
                    t_us % 1_000_000,
                    iface,
                    r.frame.id()
                );
                for b in r.frame.data() {
                    let _ = write!(line, "{b:02X}");
                }
            }
        }
        line.push('\n');
        out.write_all(line.as_bytes())?;
    }
    Ok(())
}

const FRAME_SCHEMA: &str = r#"{"type":"object","title":"mdlg.BusFrame","properties":{
"start_ns":{"type":"integer"},"end_ns":{"type":"integer"},"node":{"type":"integer"},
"node_name":{"type":"string"},"id":{"type":"integer"},"len":{"type":"integer"},
"data":{"type":"string","description":"payload, hex"},"ok":{"type":"boolean"}}}"#;

const LOAD_SCHEMA: &str = r#"{"type":"object","title":"mdlg.BusLoad","properties":{
"t_ns":{"type":"integer","description":"end of the bucket"},
"load_pct":{"type":"number","description":"busy share of the bucket"},
"window_pct":{"type":"number","description":"busy share over the sliding window"}}}"#;

/// Adds `{prefix}/bus/frames` and `{prefix}/bus/load` (sliding window of
/// `window` load buckets) channels to an MCAP writer and writes `bus`'s
/// records into them, log times shifted by `offset_ns` (the frames' end
/// instants and the buckets' ends \[ns\] + offset).
pub fn write_mcap<W: Write + Seek>(
    bus: &Bus,
    window: usize,
    prefix: &str,
    offset_ns: u64,
    out: &mut mcap::Writer<W>,
) -> mcap::McapResult<()> {
    let meta = BTreeMap::new();
    let fs = out.add_schema("mdlg.BusFrame", "jsonschema", FRAME_SCHEMA.as_bytes())?;
    let fc = out.add_channel(fs, &format!("{prefix}/bus/frames"), "json", &meta)?;
    let ls = out.add_schema("mdlg.BusLoad", "jsonschema", LOAD_SCHEMA.as_bytes())?;
    let lc = out.add_channel(ls, &format!("{prefix}/bus/load"), "json", &meta)?;
    let mut hex = String::with_capacity(128);
    for (seq, r) in bus.records().iter().enumerate() {
        hex.clear();
        for b in r.frame.data() {
            let _ = write!(hex, "{b:02x}");
        }
        let name = bus
            .node_config(r.from)
            .map(|c| c.name.as_str())
            .unwrap_or("");
        let msg = serde_json::json!({
            "start_ns": r.start_ns, "end_ns": r.end_ns, "node": r.from.0,
            "node_name": name, "id": r.frame.id(), "len": r.frame.data().len(),
            "data": hex, "ok": r.ok,
        });
        out.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: fc,
                sequence: seq as u32,
                log_time: r.end_ns + offset_ns,
                publish_time: r.start_ns + offset_ns,
            },
            msg.to_string().as_bytes(),
        )?;
    }
    let m = bus.metrics();
    let w = m.bucket_ns();
    let windowed = m.load_pct(window);
    for (k, (&busy, &win)) in m.busy_per_bucket().iter().zip(&windowed).enumerate() {
        let t = (k as u64 + 1) * w;
        let msg = serde_json::json!({
            "t_ns": t, "load_pct": 100.0 * busy as f64 / w as f64, "window_pct": win,
        });
        out.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: lc,
                sequence: k as u32,
                log_time: t + offset_ns,
                publish_time: t + offset_ns,
            },
            msg.to_string().as_bytes(),
        )?;
    }
    Ok(())
}
