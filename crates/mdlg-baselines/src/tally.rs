//! The figures every subcommand and `circle` report, computed one way:
//! frame tallies ([`FrameTally`]), error statistics ([`ErrorStats`], with
//! one rule for NaN) and candump logs ([`candump_log`]).

use mdlg_core::Trajectory;
use mdlg_wire::candump::write_line;
use mdlg_wire::timing::{exact_bits, worst_bits};
use mdlg_wire::FdFrame;
use serde::Serialize;

/// Frames, payload bytes and wire bits (exact, with stuffing as sent; and
/// the worst case any payload of those lengths could take).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct FrameTally {
    /// Frames.
    pub frames: u64,
    /// Payload bytes.
    pub payload_bytes: u64,
    /// Bits on the wire, exact.
    pub wire_bits_exact: u64,
    /// Bits on the wire, worst case for these payload lengths.
    pub wire_bits_worst: u64,
}

impl FrameTally {
    /// Counts one frame.
    pub fn add(&mut self, f: &FdFrame) {
        self.frames += 1;
        self.payload_bytes += f.data().len() as u64;
        self.wire_bits_exact += u64::from(exact_bits(f).total());
        self.wire_bits_worst += u64::from(worst_bits(f.data().len()).total());
    }

    /// The tally of `frames`.
    pub fn of<'a>(frames: impl IntoIterator<Item = &'a FdFrame>) -> Self {
        let mut t = Self::default();
        for f in frames {
            t.add(f);
        }
        t
    }
}

impl core::ops::AddAssign for FrameTally {
    fn add_assign(&mut self, o: Self) {
        self.frames += o.frames;
        self.payload_bytes += o.payload_bytes;
        self.wire_bits_exact += o.wire_bits_exact;
        self.wire_bits_worst += o.wire_bits_worst;
    }
}

/// Largest and root-mean-square of a series of errors \[rad, m, …\].
///
/// **NaN rule.** An error that is NaN or infinite (a reconstruction that
/// produced NaN, or diverged) counts as infinite, in the maximum and the
/// RMS alike: no figure ever hides a sample that was not rebuilt.
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct ErrorStats {
    max: f64,
    sq: f64,
    n: u64,
}

impl ErrorStats {
    /// Adds one error (its magnitude is taken).
    pub fn add(&mut self, e: f64) {
        let e = if e.is_finite() {
            e.abs()
        } else {
            f64::INFINITY
        };
        self.max = self.max.max(e);
        self.sq += e * e;
        self.n += 1;
    }

    /// The largest error (0 with none).
    pub fn max(&self) -> f64 {
        self.max
    }

    /// The root-mean-square error (0 with none).
    pub fn rms(&self) -> f64 {
        (self.sq / self.n.max(1) as f64).sqrt()
    }

    /// Errors added.
    pub fn count(&self) -> u64 {
        self.n
    }

    /// The errors of `recon[j][k]` against every sample of `traj`, joint by
    /// joint (a joint or sample `recon` lacks is not counted).
    pub fn between(traj: &Trajectory, recon: &[Vec<f64>]) -> Self {
        let mut s = Self::default();
        for (j, r) in recon.iter().enumerate().take(traj.joints()) {
            for (a, b) in traj.joint(j).iter().zip(r) {
                s.add(a - b);
            }
        }
        s
    }
}

/// `frames` as a candump log on `iface`, stamped 0, `gap_us`, 2·`gap_us`, … µs.
pub fn candump_log<'a>(
    frames: impl IntoIterator<Item = &'a FdFrame>,
    iface: &str,
    gap_us: u64,
) -> Result<String, core::fmt::Error> {
    candump_timed(
        frames
            .into_iter()
            .enumerate()
            .map(|(i, f)| (i as u64 * gap_us, f)),
        iface,
    )
}

/// Frames with their instants \[µs\] as a candump log on `iface`.
pub fn candump_timed<'a>(
    frames: impl IntoIterator<Item = (u64, &'a FdFrame)>,
    iface: &str,
) -> Result<String, core::fmt::Error> {
    let mut text = String::new();
    for (t, f) in frames {
        write_line(&mut text, t, iface, f)?;
        text.push('\n');
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_nan_or_infinite_error_counts_as_infinite() {
        let mut s = ErrorStats::default();
        s.add(1e-3);
        s.add(f64::NAN);
        assert_eq!(
            (s.max(), s.rms(), s.count()),
            (f64::INFINITY, f64::INFINITY, 2)
        );
        let mut s = ErrorStats::default();
        s.add(-3.0);
        s.add(4.0);
        assert_eq!(s.max(), 4.0);
        assert!((s.rms() - 12.5f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn tallies_add_up() {
        let a = FdFrame::new(0x100, &[1; 64]).unwrap();
        let b = FdFrame::new(0x020, &[0; 8]).unwrap();
        let mut t = FrameTally::of([&a]);
        t += FrameTally::of([&b]);
        assert_eq!(t, FrameTally::of([&a, &b]));
        assert_eq!((t.frames, t.payload_bytes), (2, 72));
        assert!(t.wire_bits_exact <= t.wire_bits_worst);
        let log = candump_log([&a, &b], "can0", 1000).unwrap();
        assert_eq!(log.lines().count(), 2);
        assert!(log
            .lines()
            .nth(1)
            .unwrap()
            .starts_with("(0.001000) can0 020##1"));
    }
}
