//! The MDLg workspace facade: the binaries (`circle`, `mdlg`), benchmarks and
//! end-to-end tests live in this package; the logic lives in the crates it
//! re-exports.
#![forbid(unsafe_code)]

pub use mdlg_core as core;

pub mod atoms;
pub mod baselines;
pub mod experiment;
pub mod gen;
pub mod play;
pub mod pvt;

/// Path of a file under the repository's `assets/` folder.
pub fn asset(rel: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(rel)
}

pub mod session {
    //! A master's frame schedule for one encoded stream, as a candump log:
    //! what a joint receives, stamped with arrival times \[µs\]. Used to make
    //! the recorded frame sequence the firmware plays (`assets/frames/`).

    use mdlg_core::encoder::Encoded;
    use mdlg_wire::candump::write_line;
    use mdlg_wire::msg::{encode, pack_stream, Command, Message};
    use mdlg_wire::FdFrame;

    /// Encoder settings of the recorded PVT5 frames: tol 6.98e-5 rad (the
    /// paper's worst published error, 0.004°), C1.
    pub const PVT5_PARAMS: mdlg_core::encoder::EncoderParams = mdlg_core::encoder::EncoderParams {
        tol: 6.98e-5,
        continuity: mdlg_core::poly::Continuity::C1,
        max_bubbles: mdlg_core::poly::MAX_BUBBLES,
        max_ticks: 4096,
        end_pull_growth: mdlg_core::encoder::END_PULL_SQRT,
        spans: mdlg_core::encoder::Spans::Best,
        lookahead: mdlg_core::encoder::DEFAULT_LOOKAHEAD,
        effort: mdlg_core::encoder::Effort::Best,
        warps: true,
        atoms: None,
        laws: true,
        predict: true,
    };

    /// Schedule settings \[µs\].
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct Schedule {
        /// Gap between segment frames. Default 1 ms.
        pub frame_gap_us: u64,
        /// Lead between the last segment frame of the preload and stream
        /// time 0. Default 10 ms.
        pub lead_us: u64,
        /// Time-sync period. Default 100 ms.
        pub sync_period_us: u64,
    }

    impl Default for Schedule {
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
    pub fn frames(enc: &Encoded, s: &Schedule) -> anyhow::Result<Vec<(u64, FdFrame)>> {
        let mut out = Vec::new();
        let mut k = 0u64;
        if let Some(a) = &enc.atoms {
            for f in crate::atoms::atoms_frames(a)? {
                out.push((k * s.frame_gap_us, f));
                k += 1;
            }
        }
        pack_stream(&enc.start, &enc.rows, |f| {
            out.push((k * s.frame_gap_us, f));
            k += 1;
        })?;
        let last = (k.max(1) - 1) * s.frame_gap_us;
        let start_at = last + s.lead_us;
        out.push((
            last,
            encode(&Message::Control {
                cmd: Command::End,
                at_us: last as u32,
            })?,
        ));
        out.push((
            last,
            encode(&Message::Control {
                cmd: Command::Start,
                at_us: start_at as u32,
            })?,
        ));
        let ticks = enc.ticks();
        let end = start_at + ticks * u64::from(enc.start.config.tick_us) + 200_000;
        let mut t = 0;
        let mut seq = 0u8;
        while t <= end && s.sync_period_us > 0 {
            out.push((
                t,
                encode(&Message::TimeSync {
                    seq,
                    time_ns: t * 1000,
                })?,
            ));
            seq = seq.wrapping_add(1);
            t += s.sync_period_us;
        }
        out.sort_by_key(|&(t, _)| t);
        Ok(out)
    }

    /// [`frames`] as a candump log on `can0`.
    pub fn log(enc: &Encoded, s: &Schedule) -> anyhow::Result<String> {
        let mut text = String::new();
        for (t, f) in frames(enc, s)? {
            write_line(&mut text, t, "can0", &f)?;
            text.push('\n');
        }
        Ok(text)
    }
}
