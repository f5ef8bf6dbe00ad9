//! `mdlg inspect`: frames, payload bytes and wire bits of a candump log per
//! message kind.

use std::path::PathBuf;

use anyhow::Result;
use mdlg_wire::msg::{decode, Message};
use mdlg_wire::timing::{exact_bits, worst_bits};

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
    let mut kinds: std::collections::BTreeMap<&str, (usize, usize, u64, u64)> = Default::default();
    for (_, f) in &log {
        let baseline =
            mdlg::baselines::Kind::from_id(f.id())
                .map(|k| k.name())
                .or((mdlg::baselines::ID_PAPER..mdlg::baselines::ID_PAPER + 16)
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
        let e = kinds.entry(kind).or_default();
        e.0 += 1;
        e.1 += f.data().len();
        e.2 += u64::from(exact_bits(f).total());
        e.3 += u64::from(worst_bits(f.data().len()).total());
    }
    let total = kinds.values().fold((0, 0, 0, 0), |a, v| {
        (a.0 + v.0, a.1 + v.1, a.2 + v.2, a.3 + v.3)
    });
    if json {
        let per: serde_json::Map<String, serde_json::Value> = kinds
            .iter()
            .map(|(k, v)| (k.to_string(), serde_json::json!({"frames": v.0, "payload_bytes": v.1, "wire_bits_exact": v.2, "wire_bits_worst": v.3})))
            .collect();
        println!(
            "{}",
            serde_json::json!({"kinds": per, "total": {"frames": total.0, "payload_bytes": total.1, "wire_bits_exact": total.2, "wire_bits_worst": total.3}})
        );
    } else {
        println!(
            "{:<16} {:>7} {:>9} {:>11} {:>11}",
            "kind", "frames", "payload", "bits exact", "bits worst"
        );
        for (k, v) in kinds.iter().chain(std::iter::once((&"total", &total))) {
            println!("{:<16} {:>7} {:>9} {:>11} {:>11}", k, v.0, v.1, v.2, v.3);
        }
    }
    Ok(())
}
