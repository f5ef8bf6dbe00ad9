//! A fixed frame schedule for one encoded stream, as a candump log:
//! what a joint receives, stamped with arrival times \[µs\]. Used to make
//! the recorded frame sequence the firmware plays (`assets/frames/`).

use mdlg_core::encoder::{Encoded, EncoderParams};
use mdlg_secure::{Key, Secure, TRAILER};
use mdlg_wire::msg::{encode_with, pack_stream_with_trailer, Command, Message};
use mdlg_wire::FdFrame;

/// Encoder settings of the recorded PVT5 frames: tol 6.98e-5 rad (the
/// paper's worst published error, 0.004°), C1.
pub const PVT5_PARAMS: EncoderParams = EncoderParams {
    tol: 6.98e-5,
    ..EncoderParams::DEFAULT
};

/// When the recorded frames are sent \[µs\].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameTiming {
    /// Gap between segment frames. Default 1 ms.
    pub frame_gap_us: u64,
    /// Lead between the last segment frame of the preload and stream
    /// time 0. Default 10 ms.
    pub lead_us: u64,
    /// Time-sync period. Default 100 ms.
    pub sync_period_us: u64,
}

impl Default for FrameTiming {
    fn default() -> Self {
        Self {
            frame_gap_us: 1000,
            lead_us: 10_000,
            sync_period_us: 100_000,
        }
    }
}

/// The frames of `enc` with their send instants: the learned-atoms
/// setup transfer if the stream uses atoms, segment frames, `End`,
/// `Start` (stream time 0 after the lead), time syncs until the stream's
/// end + 0.2 s. Sorted by time; ties keep that order.
pub fn frames(enc: &Encoded, s: &FrameTiming) -> anyhow::Result<Vec<(u64, FdFrame)>> {
    frames_with(enc, s, 0)
}

/// [`frames`] with `trailer` bytes left at the end of each (the secured
/// layout, unsealed).
fn frames_with(
    enc: &Encoded,
    s: &FrameTiming,
    trailer: usize,
) -> anyhow::Result<Vec<(u64, FdFrame)>> {
    let mut out = Vec::new();
    let mut k = 0u64;
    if let Some(a) = &enc.atoms {
        for f in crate::learn::atoms_frames_with(a, trailer)? {
            out.push((k * s.frame_gap_us, f));
            k += 1;
        }
    }
    pack_stream_with_trailer(&enc.start, &enc.rows, trailer, |f| {
        out.push((k * s.frame_gap_us, f));
        k += 1;
    })?;
    let last = (k.max(1) - 1) * s.frame_gap_us;
    let start_at = last + s.lead_us;
    out.push((
        last,
        encode_with(
            &Message::Control {
                cmd: Command::End,
                at_us: last as u32,
            },
            trailer,
        )?,
    ));
    out.push((
        last,
        encode_with(
            &Message::Control {
                cmd: Command::Start,
                at_us: start_at as u32,
            },
            trailer,
        )?,
    ));
    let ticks = enc.ticks();
    let end = start_at + ticks * u64::from(enc.start.config.tick_us) + 200_000;
    let mut t = 0;
    let mut seq = 0u8;
    while t <= end && s.sync_period_us > 0 {
        out.push((
            t,
            encode_with(
                &Message::TimeSync {
                    seq,
                    time_ns: t * 1000,
                },
                trailer,
            )?,
        ));
        seq = seq.wrapping_add(1);
        t += s.sync_period_us;
    }
    out.sort_by_key(|&(t, _)| t);
    Ok(out)
}

/// [`frames`] as a candump log on `can0`.
pub fn log(enc: &Encoded, s: &FrameTiming) -> anyhow::Result<String> {
    let frames = frames(enc, s)?;
    Ok(mdlg_baselines::tally::candump_timed(
        frames.iter().map(|(t, f)| (*t, f)),
        "can0",
    )?)
}

/// [`frames`] in the secured mode: session `session`'s announcement at
/// time 0, then every frame sealed in that session under `key` (in time
/// order, so each identifier's counter rises with time). A joint holding
/// `key` with a session floor below `session` plays it as [`frames`].
pub fn secured_frames(
    enc: &Encoded,
    s: &FrameTiming,
    key: Key,
    session: u32,
    nonce: [u8; 8],
) -> anyhow::Result<Vec<(u64, FdFrame)>> {
    let mut sec = Secure::new(key, 0);
    let mut out = vec![(0, sec.announce(session, nonce)?)];
    for (t, f) in frames_with(enc, s, TRAILER)? {
        out.push((t, sec.seal(&f)?));
    }
    Ok(out)
}

/// [`secured_frames`] as a candump log on `can0`, under
/// [`joint_sim::checksum::RECORDING_KEY`], session 1.
pub fn log_secured(enc: &Encoded, s: &FrameTiming) -> anyhow::Result<String> {
    let frames = secured_frames(enc, s, joint_sim::checksum::RECORDING_KEY, 1, *b"recorded")?;
    Ok(mdlg_baselines::tally::candump_timed(
        frames.iter().map(|(t, f)| (*t, f)),
        "can0",
    )?)
}
