//! The start record: a stream's configuration and each joint's start
//! position ([`StartRecord`]).

use super::{Predictors, StreamConfig, StreamError, MAX_COEF_MAGNITUDE, MAX_JOINTS};
use crate::bits::{signed_eg_len, BitCounter, BitError, BitReader, BitSink};
use crate::poly::Continuity;

const TICK_US_K: u32 = 8;

/// Configuration plus each joint's start position (in units of Q). The
/// joints start at rest: velocity and acceleration 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StartRecord {
    /// The configuration.
    pub config: StreamConfig,
    /// Start positions in units of `Q`; entries past `joints` are 0.
    pub p0: [i64; MAX_JOINTS],
}

impl StartRecord {
    fn p0_k(z: i64) -> u32 {
        // The order that makes this value's code shortest.
        (0..32u32).min_by_key(|&k| signed_eg_len(z, k)).unwrap_or(0)
    }

    /// Bits this record takes.
    pub fn bit_len(&self) -> u32 {
        BitCounter::count(|c| self.write(c))
    }

    /// Appends the record to `w`.
    pub fn write(&self, w: &mut impl BitSink) -> Result<(), BitError> {
        let c = &self.config;
        w.bits(c.cont.order() as u64, 2)?;
        w.bits(u64::from(c.joints - 1), 3)?;
        w.bits((i64::from(c.exp) + 64) as u64, 7)?;
        w.eg(u64::from(c.tick_us - 1), TICK_US_K)?;
        w.bits(u64::from(c.span_k.min(15)), 4)?;
        w.bit(c.atoms.is_some())?;
        if let Some(t) = c.atoms {
            w.bits(u64::from(t), 8)?;
        }
        w.bit(c.warps)?;
        w.bit(c.laws)?;
        c.pred.write(c.joints, w)?;
        for &z in &self.p0[..usize::from(c.joints)] {
            let k = Self::p0_k(z);
            w.bits(u64::from(k), 5)?;
            w.signed_eg(z, k)?;
        }
        Ok(())
    }

    /// Reads a start record.
    pub fn read(r: &mut BitReader<'_>) -> Result<Self, StreamError> {
        let cont = r.bits(2)? as u8;
        let cont = Continuity::from_order(cont).ok_or(StreamError::BadContinuity(cont))?;
        let joints = r.bits(3)? as u8 + 1;
        let exp = (r.bits(7)? as i64 - 64) as i8;
        let tick = r.eg(TICK_US_K)? + 1;
        if tick > 1_000_000 {
            return Err(StreamError::BadTick(tick));
        }
        let span_k = r.bits(4)? as u8;
        let atoms = if r.bit()? {
            Some(r.bits(8)? as u8)
        } else {
            None
        };
        let warps = r.bit()?;
        let laws = r.bit()?;
        if laws && cont.order() > 1 {
            return Err(StreamError::BadLaw);
        }
        let pred = Predictors::read(joints, r)?;
        let config = StreamConfig {
            joints,
            cont,
            exp,
            tick_us: tick as u32,
            span_k,
            atoms,
            warps,
            laws,
            pred,
        };
        let mut p0 = [0i64; MAX_JOINTS];
        for z in &mut p0[..usize::from(joints)] {
            let k = r.bits(5)? as u32;
            *z = r.signed_eg(k)?;
            if z.unsigned_abs() > MAX_COEF_MAGNITUDE as u64 {
                return Err(StreamError::CoefficientRange);
            }
        }
        Ok(Self { config, p0 })
    }
}
