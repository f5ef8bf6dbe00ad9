//! A row's time-law field (streams with laws): a flag and, if set, the
//! law's knots and end speeds ([`Law`]).

use super::{StreamConfig, StreamError};
use crate::bits::{BitCounter, BitError, BitReader, BitSink};
use crate::poly::{Law, LAW_SPEED_UNIT};

/// Exp-Golomb order of a law's end speeds.
pub(super) const LAW_SPEED_K: u32 = 6;

/// Bits of a law's knot fields.
const LAW_KNOT_BITS: u32 = 12;

/// Bits of a row's law field in a stream with laws: the flag, and the law.
pub fn law_len(law: Option<&Law>) -> u32 {
    BitCounter::count(|c| write_law(law, c))
}

/// Appends a row's law field to `w`.
pub(super) fn write_law(law: Option<&Law>, w: &mut impl BitSink) -> Result<(), BitError> {
    w.bit(law.is_some())?;
    if let Some(l) = law {
        w.bits(u64::from(l.ta), LAW_KNOT_BITS)?;
        w.bits(u64::from(l.te), LAW_KNOT_BITS)?;
        if l.ta > 0 {
            w.eg(u64::from(l.s0), LAW_SPEED_K)?;
        }
        if l.te > 0 {
            w.eg(u64::from(l.s1), LAW_SPEED_K)?;
        }
    }
    Ok(())
}

/// Reads a row's law field.
pub(super) fn read_law(
    cfg: &StreamConfig,
    r: &mut BitReader<'_>,
) -> Result<Option<Law>, StreamError> {
    if !r.bit()? {
        return Ok(None);
    }
    let ta = r.bits(LAW_KNOT_BITS)? as u16;
    let te = r.bits(LAW_KNOT_BITS)? as u16;
    let mut speed = |on: bool| -> Result<u16, StreamError> {
        if !on {
            return Ok(0);
        }
        let v = r.eg(LAW_SPEED_K)?;
        if v > u64::from(LAW_SPEED_UNIT) {
            return Err(StreamError::BadLaw);
        }
        Ok(v as u16)
    };
    let s0 = speed(ta > 0)?;
    let s1 = speed(te > 0)?;
    let law = Law { ta, te, s0, s1 };
    if !law.is_valid() || cfg.cont.order() > 1 {
        return Err(StreamError::BadLaw);
    }
    Ok(Some(law))
}
