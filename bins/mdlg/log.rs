//! Reading candump logs back: frames with their instants, and the stream
//! (start record, rows, learned atoms) they carry.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use mdlg_core::stream::{LearnedAtoms, Row, StartRecord};
use mdlg_wire::candump::parse_line;
use mdlg_wire::msg::{decode, Message, SegmentReader};
use mdlg_wire::FdFrame;

pub(crate) fn read_log(path: &PathBuf) -> Result<Vec<(u64, FdFrame)>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let (t, _, f) =
            parse_line(line).map_err(|e| anyhow::anyhow!("{}:{}: {e}", path.display(), i + 1))?;
        out.push((t, f));
    }
    Ok(out)
}

/// Decodes a log's setup frames (learned atoms, if any) and segment frames
/// into the start record, the rows and the atoms.
pub(crate) fn stream_of(
    frames: &[(u64, FdFrame)],
) -> Result<(StartRecord, Vec<Row>, Option<LearnedAtoms>)> {
    let mut rd = SegmentReader::new();
    let mut start = None;
    let mut rows = Vec::new();
    let mut buf =
        vec![0u8; mdlg_core::stream::LearnedAtoms::byte_len(mdlg_core::stream::MAX_ATOMS)];
    let mut setup = mdlg_wire::setup::SetupReader::new(&mut buf);
    let mut atoms = None;
    for (i, (_, f)) in frames.iter().enumerate() {
        match decode(f).with_context(|| format!("frame {}", i + 1))? {
            Message::Segments(s) => {
                rd.read(&s, |st| start = Some(*st), |r| rows.push(*r))
                    .with_context(|| format!("frame {}", i + 1))?;
            }
            Message::Setup(_) => {
                setup
                    .on_frame(f)
                    .map_err(|e| anyhow::anyhow!("frame {}: {e}", i + 1))?;
                if let Some((_, mdlg::learn::SETUP_LEARNED_ATOMS, data)) = setup.data() {
                    atoms = Some(
                        LearnedAtoms::from_bytes(data)
                            .with_context(|| format!("frame {}: learned atoms", i + 1))?,
                    );
                }
            }
            _ => {}
        }
    }
    match start {
        Some(s) => Ok((s, rows, atoms)),
        None => bail!("no start record in the log"),
    }
}
