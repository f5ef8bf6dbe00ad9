//! `mdlg inspect`: frames, payload bytes and wire bits of a candump log per
//! message kind.

use std::path::PathBuf;

use anyhow::Result;
use mdlg_baselines::tally::FrameTally;
use mdlg_wire::msg::{decode, Message};

use crate::log::read_log;

/// Options of `mdlg inspect`.
#[derive(clap::Args)]
pub(crate) struct Args {
    /// Input candump log.
    frames: PathBuf,
    /// JSON output.
    #[arg(long)]
    json: bool,
}

/// Runs `mdlg inspect`.
pub(crate) fn run(a: Args) -> Result<()> {
    let Args { frames, json } = a;
    let log = read_log(&frames)?;
    let mut kinds: std::collections::BTreeMap<&str, FrameTally> = Default::default();
    for (_, f) in &log {
        let baseline =
            mdlg_baselines::Kind::from_id(f.id())
                .map(|k| k.name())
                .or((mdlg_baselines::ID_PAPER..mdlg_baselines::ID_PAPER + 16)
                    .contains(&f.id())
                    .then_some("paper"));
        let kind = match decode(f) {
            _ if baseline.is_some() => baseline.unwrap_or_default(),
            Ok(Message::Setup(_)) => "setup",
            Ok(Message::Segments(_)) => "segments",
            Ok(Message::Control { .. }) => "control",
            Ok(Message::EmergencyStop { .. }) => "emergency_stop",
            Ok(Message::TimeSync { .. }) => "time_sync",
            Ok(Message::Status(_)) => "status",
            Ok(_) => "other",
            Err(_) => "invalid",
        };
        kinds.entry(kind).or_default().add(f);
    }
    let mut total = FrameTally::default();
    for v in kinds.values() {
        total += *v;
    }
    if json {
        let per: serde_json::Map<String, serde_json::Value> = kinds
            .iter()
            .map(|(k, v)| (k.to_string(), serde_json::json!(v)))
            .collect();
        println!("{}", serde_json::json!({"kinds": per, "total": total}));
    } else {
        println!(
            "{:<16} {:>7} {:>9} {:>11} {:>11}",
            "kind", "frames", "payload", "bits exact", "bits worst"
        );
        for (k, v) in kinds.iter().chain(std::iter::once((&"total", &total))) {
            println!(
                "{:<16} {:>7} {:>9} {:>11} {:>11}",
                k, v.frames, v.payload_bytes, v.wire_bits_exact, v.wire_bits_worst
            );
        }
    }
    Ok(())
}
