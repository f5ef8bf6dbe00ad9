//! The stream's configuration ([`StreamConfig`], carried by the start
//! record) and the predictor declaration ([`Predictors`]).

use super::{StreamError, MAX_JOINTS};
use crate::bits::{BitError, BitReader, BitSink};
use crate::poly::Continuity;

/// Stream configuration, sent once in the start record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamConfig {
    /// Joints, 1 ..= [`MAX_JOINTS`].
    pub joints: u8,
    /// Continuity at joins.
    pub cont: Continuity,
    /// Quantisation unit `Q = 2^exp` \[rad\], −64 ..= 63.
    pub exp: i8,
    /// Knot tick \[µs\], 1 ..= 1,000,000: segment spans are whole ticks.
    pub tick_us: u32,
    /// Exp-Golomb order of segment spans, 0 ..= 15 ([`span_order`] picks it
    /// from the tick).
    pub span_k: u8,
    /// The tag of the learned atoms ([`LearnedAtoms`](crate::stream::LearnedAtoms)) the stream's blocks
    /// may use, sent beforehand as setup traffic; `None`: bubbles only (and
    /// no per-block atom flag).
    pub atoms: Option<u8>,
    /// Blocks may carry a time warp ([`Block::warp`](crate::stream::Block::warp)); `false`: no per-block
    /// warp flag.
    pub warps: bool,
    /// Rows may carry a shared time law ([`Row::law`](crate::stream::Row::law)); `false`: no per-row
    /// law flag. Only under C0 and C1.
    pub laws: bool,
    /// Which joints' blocks may be predicted from earlier joints' in the
    /// same row ([`Predictors`]).
    pub pred: Predictors,
    /// Blocks may have up to [`MAX_BUBBLES`](crate::poly::MAX_BUBBLES)
    /// bubbles and code their bubble coefficients with a 4-bit order and a
    /// decay ([`Block::kd`](crate::stream::Block::kd)); `false`: up to
    /// [`NARROW_BUBBLES`], a block with that many ends its shape code
    /// without a zero (one bit shorter), and one 3-bit order.
    pub wide: bool,
    /// Blocks may be jerk profiles ([`Block::profile`](crate::stream::Block::profile)):
    /// each block not predicted starts with one bit saying whether it is
    /// one. Only under C2 (the start record's continuity code 3).
    pub profiles: bool,
}

/// Most bubbles of a block in a stream without [`StreamConfig::wide`].
pub const NARROW_BUBBLES: usize = 12;

impl StreamConfig {
    /// Largest exp-Golomb order of a block's bubble coefficients:
    /// [`MAX_GOLOMB`](crate::stream::MAX_GOLOMB), or
    /// [`MAX_WIDE_GOLOMB`](crate::stream::MAX_WIDE_GOLOMB) in a wide stream.
    pub fn max_bubble_order(&self) -> u8 {
        if self.wide {
            super::MAX_WIDE_GOLOMB
        } else {
            super::MAX_GOLOMB
        }
    }

    /// Largest shape code `u` of a block (one end-point term set plus
    /// `u − 1` bubbles).
    pub fn max_shape(&self) -> u8 {
        1 + if self.wide {
            crate::poly::MAX_BUBBLES as u8
        } else {
            NARROW_BUBBLES as u8
        }
    }
}

/// Inter-joint prediction: a joint whose position is (nearly) a fixed sum
/// or difference of earlier joints' (a parallelogram linkage, a wrist that
/// keeps the tool's orientation: the paper's circle has q₅ = 90° − q₂ − q₃)
/// may code only the difference. For joint `j`, bit `m` of `plus[j]`
/// (`minus[j]`) means weight +1 (−1) on joint `m < j`. In a row where every
/// predictor of `j` is a member with `j`'s span and a block with
/// coefficients (all with one warp), `j`'s block carries one bit `p`; if 1,
/// its coefficients are added to the weighted sum of the predictors'
/// (decoded, in radians) and it runs on their warp or law.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Predictors {
    /// Joints with weight +1, per predicted joint.
    pub plus: [u8; MAX_JOINTS],
    /// Joints with weight −1, per predicted joint.
    pub minus: [u8; MAX_JOINTS],
}

impl Predictors {
    /// Whether any joint is predicted.
    pub fn any(&self) -> bool {
        self.plus.iter().chain(&self.minus).any(|&m| m != 0)
    }

    /// The predictors of joint `j` (bit `m`: joint `m`).
    pub fn of(&self, j: usize) -> u8 {
        self.plus[j] | self.minus[j]
    }

    /// The joints whose coefficients joint `j`'s segments are built from
    /// (bit `m`: joint `m`): `j` and its predictors, theirs, and so on.
    pub fn needs(&self, j: usize) -> u8 {
        let mut need = 1u8 << j.min(MAX_JOINTS - 1);
        // Predictors are earlier joints: one pass from `j` down.
        for m in (0..=j.min(MAX_JOINTS - 1)).rev() {
            if need >> m & 1 == 1 {
                need |= self.of(m);
            }
        }
        need
    }

    /// Weight of predictor `m` for joint `j` (0, 1 or −1).
    pub fn weight(&self, j: usize, m: usize) -> f64 {
        if self.plus[j] & (1 << m) != 0 {
            1.0
        } else if self.minus[j] & (1 << m) != 0 {
            -1.0
        } else {
            0.0
        }
    }

    /// Whether only earlier joints predict, with one weight each.
    pub fn is_valid(&self, joints: u8) -> bool {
        (0..MAX_JOINTS).all(|j| {
            let below = if j < usize::from(joints) {
                (1u16 << j) as u8 - 1
            } else {
                0
            };
            self.plus[j] & self.minus[j] == 0 && self.of(j) & !below == 0
        })
    }

    pub(super) fn write(&self, joints: u8, w: &mut impl BitSink) -> Result<(), BitError> {
        w.bit(self.any())?;
        if !self.any() {
            return Ok(());
        }
        for j in 1..usize::from(joints) {
            w.bit(self.of(j) != 0)?;
            if self.of(j) != 0 {
                for m in 0..j {
                    let code = match self.weight(j, m) {
                        w if w > 0.0 => 1,
                        w if w < 0.0 => 2,
                        _ => 0,
                    };
                    w.bits(code, 2)?;
                }
            }
        }
        Ok(())
    }

    pub(super) fn read(joints: u8, r: &mut BitReader<'_>) -> Result<Self, StreamError> {
        let mut p = Predictors::default();
        if !r.bit()? {
            return Ok(p);
        }
        for j in 1..usize::from(joints) {
            if r.bit()? {
                for m in 0..j {
                    match r.bits(2)? {
                        0 => {}
                        1 => p.plus[j] |= 1 << m,
                        2 => p.minus[j] |= 1 << m,
                        _ => return Err(StreamError::BadPredictor),
                    }
                }
                if p.of(j) == 0 {
                    return Err(StreamError::BadPredictor);
                }
            }
        }
        if !p.any() {
            return Err(StreamError::BadPredictor);
        }
        Ok(p)
    }
}

/// The span order for a tick of `tick_us`: spans up to about 256 ms cost
/// the order + 1 bits. Measured on `mdlg gen` trajectories at 1 ms with
/// `mdlg encode --json`, fixed orders 3/5/7/8/9: 8 gave the fewest wire bits
/// on 7 of 8 cases (for example `demo` at 1e-5 rad: 38,729 / 38,923 / 37,541
/// / 36,899 / 36,678).
pub fn span_order(tick_us: u32) -> u8 {
    let mut k = 0u8;
    while k < 15 && (u64::from(tick_us) << (k + 1)) <= 256_000 * 3 / 2 {
        k += 1;
    }
    k
}

impl StreamConfig {
    /// `Q` \[rad\].
    pub fn unit(&self) -> f64 {
        pow2(i32::from(self.exp))
    }
    /// The tick \[s\].
    pub fn tick(&self) -> f64 {
        f64::from(self.tick_us) * 1e-6
    }
    /// Step for exponent `s` \[rad\]: `Q·2^−s`.
    pub fn step(&self, s: u8) -> f64 {
        pow2(i32::from(self.exp) - i32::from(s))
    }

    /// `z` steps of exponent `s` \[rad\]: `z · step(s)`, bit for bit, built
    /// from the bits when it is a normal number (every coefficient of a
    /// stream is), which spares a drive's MCU a software f64 conversion
    /// and multiplication per coefficient.
    #[inline]
    pub fn steps(&self, z: i64, s: u8) -> f64 {
        scaled(z, i32::from(self.exp) - i32::from(s))
    }
}

/// `2^e` exactly (0 below the least subnormal, infinite above the
/// greatest finite power): built from its bits, since a joint computes
/// every step with it and a Cortex-M4F does f64 arithmetic in software.
pub fn pow2(e: i32) -> f64 {
    if e > 1023 {
        f64::INFINITY
    } else if e >= -1022 {
        f64::from_bits(((e + 1023) as u64) << 52)
    } else if e >= -1074 {
        f64::from_bits(1u64 << (e + 1074))
    } else {
        0.0
    }
}

/// `z · 2^e`, exactly when `|z|` < 2⁵³ (as `z as f64 * pow2(e)` is).
#[inline]
pub fn scaled(z: i64, e: i32) -> f64 {
    let m = z.unsigned_abs();
    if m == 0 || m >= 1 << 53 {
        return z as f64 * pow2(e);
    }
    let lz = m.leading_zeros() as i32;
    // The exponent of the leading bit, biased.
    let biased = 63 - lz + e + 1023;
    if !(1..=2046).contains(&biased) {
        return z as f64 * pow2(e);
    }
    // The bits below the leading one, at the top of the 52-bit fraction.
    let frac = ((m << lz) << 1) >> 12;
    let sign = u64::from(z < 0) << 63;
    f64::from_bits(sign | (biased as u64) << 52 | frac)
}

#[cfg(test)]
mod pow2_tests {
    use proptest::prelude::*;

    proptest! {
        /// The bit construction is the conversion and multiplication.
        #[test]
        fn scaled_is_the_product(z in any::<i64>(), small in -(1i64 << 41)..(1i64 << 41), e in -1200i32..1200) {
            for z in [z, small, z >> 11, 0, 1, -1] {
                let want = z as f64 * super::pow2(e);
                prop_assert_eq!(super::scaled(z, e).to_bits(), want.to_bits(), "{} 2^{}", z, e);
            }
        }
    }

    /// The bit construction equals repeated doubling or halving, the
    /// definition, over the whole exponent range and beyond.
    #[test]
    fn pow2_is_the_repeated_product() {
        for e in -1100i32..=1100 {
            let mut v = 1.0f64;
            for _ in 0..e.unsigned_abs() {
                v *= if e >= 0 { 2.0 } else { 0.5 };
            }
            assert_eq!(super::pow2(e).to_bits(), v.to_bits(), "2^{e}");
        }
    }
}
