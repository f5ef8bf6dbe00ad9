//! The start record: a stream's configuration and each joint's start
//! position ([`StartRecord`]).

use super::{Predictors, StreamConfig, StreamError, MAX_COEF_MAGNITUDE, MAX_JOINTS};
use crate::bits::{signed_eg_len, BitCounter, BitError, BitReader, BitSink};
use crate::poly::Continuity;

const TICK_US_K: u32 = 8;

/// Binary places of a start velocity below `Q` per tick: the velocity
/// unit is `Q·2^−VELOCITY_SHIFT` per tick.
pub const VELOCITY_SHIFT: i32 = 6;

/// Configuration plus each joint's start position and velocity (in units of
/// Q and of [`StartRecord::velocity_unit`]). The start acceleration is 0; a
/// stream whose every `v0` is 0 starts at rest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StartRecord {
    /// The configuration.
    pub config: StreamConfig,
    /// Start positions in units of `Q`; entries past `joints` are 0.
    pub p0: [i64; MAX_JOINTS],
    /// Start velocities in units of `Q·2^−6` per tick; entries past
    /// `joints` are 0. Nonzero for trajectories that begin in motion (a
    /// lap of a cyclic motion, a recording cut mid-move).
    pub v0: [i64; MAX_JOINTS],
}

impl StartRecord {
    /// A record whose joints start at rest at `p0`.
    pub fn at_rest(config: StreamConfig, p0: [i64; MAX_JOINTS]) -> Self {
        Self {
            config,
            p0,
            v0: [0; MAX_JOINTS],
        }
    }

    /// The unit of `v0` \[rad/s\]: `Q·2^−6` per tick.
    pub fn velocity_unit(config: &StreamConfig) -> f64 {
        config.unit() * super::pow2(-VELOCITY_SHIFT) / config.tick()
    }

    /// Joint `j`'s start state: position, velocity, zero acceleration (the
    /// arithmetic every reader and the encoder share).
    pub fn state(&self, j: usize) -> crate::poly::State {
        crate::poly::State {
            p: self.p0[j] as f64 * self.config.unit(),
            v: self.v0[j] as f64 * Self::velocity_unit(&self.config),
            a: 0.0,
        }
    }

    fn moving(&self) -> bool {
        self.v0[..usize::from(self.config.joints)]
            .iter()
            .any(|&v| v != 0)
    }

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
        // Code 3: C2 with jerk profiles.
        let code = if c.profiles { 3 } else { c.cont.order() as u64 };
        w.bits(code, 2)?;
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
        w.bit(c.wide)?;
        c.pred.write(c.joints, w)?;
        let moving = self.moving();
        w.bit(moving)?;
        let n = usize::from(c.joints);
        for (&z, &v) in self.p0[..n].iter().zip(&self.v0[..n]) {
            for (x, on) in [(z, true), (v, moving)] {
                if on {
                    let k = Self::p0_k(x);
                    w.bits(u64::from(k), 5)?;
                    w.signed_eg(x, k)?;
                }
            }
        }
        Ok(())
    }

    /// Reads a start record.
    pub fn read(r: &mut BitReader<'_>) -> Result<Self, StreamError> {
        let code = r.bits(2)? as u8;
        let profiles = code == 3;
        let cont = if profiles {
            Continuity::C2
        } else {
            Continuity::from_order(code).ok_or(StreamError::BadContinuity(code))?
        };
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
        let wide = r.bit()?;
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
            wide,
            profiles,
        };
        let moving = r.bit()?;
        let (mut p0, mut v0) = ([0i64; MAX_JOINTS], [0i64; MAX_JOINTS]);
        let n = usize::from(joints);
        for (z, v) in p0[..n].iter_mut().zip(&mut v0[..n]) {
            for (x, on) in [(z, true), (v, moving)] {
                if on {
                    let k = r.bits(5)? as u32;
                    *x = r.signed_eg(k)?;
                    if x.unsigned_abs() > MAX_COEF_MAGNITUDE as u64 {
                        return Err(StreamError::CoefficientRange);
                    }
                }
            }
        }
        Ok(Self { config, p0, v0 })
    }
}
