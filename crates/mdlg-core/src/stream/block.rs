//! One joint's block in a row: shape, step, Golomb orders, flags and the
//! quantised coefficients ([`Block`]).

use super::{StreamConfig, StreamError, MAX_ATOMS, MAX_COEF_MAGNITUDE, MAX_DECAY, MAX_STEP_EXP};
use crate::bits::{BitCounter, BitError, BitReader, BitSink};
use crate::poly::{Continuity, MAX_COEFS, MAX_PHASES, MAX_PROFILE_TICKS, PHASE_UNIT};

/// Largest |warp step| of a block: warps are `k/8`, |k| ≤ 8.
pub const MAX_WARP: i8 = 8;

/// One joint's coefficients in a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Block {
    /// Coefficients: 0 (the inherited extrapolation alone), or
    /// `r + 1 + bubbles` with bubbles ≤ [`MAX_BUBBLES`](crate::poly::MAX_BUBBLES)
    /// ([`StreamConfig::max_shape`]).
    pub n: u8,
    /// Step exponent: step = `Q·2^−s`, 0 ..= [`MAX_STEP_EXP`].
    pub s: u8,
    /// Exp-Golomb order of the end-point coefficients, 0 ..= 15.
    pub k: u8,
    /// Exp-Golomb order of the first bubble coefficient, 0 ..=
    /// [`StreamConfig::max_bubble_order`].
    pub kb: u8,
    /// How the bubble coefficients' order falls with their index m (0 for
    /// the first bubble), 0 ..= [`MAX_DECAY`]: order `kb − ⌊m·d⌋` (at
    /// least 0) with d = 0, ¼, ½, 1 ([`decay_shift`]). Only in wide streams,
    /// where a smooth lap's coefficients fall by orders of magnitude along
    /// the block; 0 elsewhere.
    pub kd: u8,
    /// Coefficients in steps.
    pub z: [i64; MAX_COEFS],
    /// The terms after the end-point ones are learned atoms (one per atom,
    /// in alphabet order) instead of bubbles. Only in streams with atoms.
    pub atoms: bool,
    /// Time warp in eighths, −[`MAX_WARP`] ..= [`MAX_WARP`]: the segment's
    /// polynomial runs on `u = τ + (warp/8)·τ(1 − τ)`
    /// ([`crate::poly::warp`]). Only in streams with warps, only with
    /// coefficients.
    pub warp: i8,
    /// The coefficients are a residual on the joint's prediction from
    /// earlier joints ([`Predictors`](crate::stream::Predictors)); then no warp field (the
    /// predictors' warp or law applies), and `n` may be 0.
    pub pred: bool,
    /// A jerk profile instead of coefficients (streams with
    /// [`StreamConfig::profiles`], blocks not predicted); then every other
    /// field is 0.
    pub profile: Option<ProfileBlock>,
}

/// A jerk-profile block's fields ([`crate::poly::JerkProfile`] is the
/// segment it describes): the jerk magnitude, and per phase its jerk
/// direction and (but for the last, which runs to the segment's end) its
/// length.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ProfileBlock {
    /// `J` as IEEE f32 bits \[rad per tick³\], finite and > 0; `None`:
    /// the J of this joint's previous profile block.
    pub jerk: Option<u32>,
    /// Phases, 1 ..= [`MAX_PHASES`].
    pub n: u8,
    /// Each phase's jerk direction: −1, 0 or +1.
    pub dir: [i8; MAX_PHASES],
    /// The lengths of phases `0 .. n − 1` in units of [`Self::unit`], ≥ 1;
    /// their sum is below the segment's span.
    pub len: [u32; MAX_PHASES],
    /// Exp-Golomb order of `len − 1`, 0 ..= 15.
    pub k: u8,
    /// Resolution of the lengths, 0 ..= [`MAX_PROFILE_RES`]: units of
    /// `2^(7 − res)` / [`PHASE_UNIT`] tick, from 1/64 tick (0) to 1/8192
    /// (7). A looser tolerance takes coarser lengths; a long cruise, whose
    /// speed the lengths before it set, finer ones.
    pub res: u8,
}

/// Finest [`ProfileBlock::res`].
pub const MAX_PROFILE_RES: u8 = 7;

impl ProfileBlock {
    /// One length unit in 1/[`PHASE_UNIT`] tick.
    pub fn unit(&self) -> u32 {
        1 << (MAX_PROFILE_RES - self.res.min(MAX_PROFILE_RES))
    }

    /// Sum of the coded phase lengths \[1/[`PHASE_UNIT`] tick\].
    pub fn coded_len(&self) -> u64 {
        let n = usize::from(self.n).clamp(1, MAX_PHASES);
        let u = u64::from(self.unit());
        self.len[..n - 1].iter().map(|&l| u64::from(l) * u).sum()
    }

    /// Whether the block fits a segment of `ticks` ticks.
    pub fn fits(&self, ticks: u32) -> bool {
        let n = usize::from(self.n);
        (1..=MAX_PHASES).contains(&n)
            && self.res <= MAX_PROFILE_RES
            && ticks < MAX_PROFILE_TICKS
            && self.len[..n - 1].iter().all(|&l| l >= 1)
            && self.coded_len() < u64::from(ticks) * u64::from(PHASE_UNIT)
            && self.dir[..n].iter().all(|d| (-1..=1).contains(d))
            && self.jerk.is_none_or(|b| {
                let j = f32::from_bits(b);
                j.is_finite() && j > 0.0
            })
    }

    fn write(&self, w: &mut impl BitSink) -> Result<(), BitError> {
        w.bit(self.jerk.is_none())?;
        if let Some(b) = self.jerk {
            w.bits(u64::from(b), 32)?;
        }
        let n = usize::from(self.n).clamp(1, MAX_PHASES);
        w.eg(n as u64 - 1, PHASE_COUNT_K)?;
        w.bits(u64::from(self.res.min(MAX_PROFILE_RES)), 3)?;
        w.bits(u64::from(self.k.min(15)), 4)?;
        for i in 0..n {
            match self.dir[i] {
                0 => w.bit(false)?,
                d => {
                    w.bit(true)?;
                    w.bit(d < 0)?;
                }
            }
            if i + 1 < n {
                w.eg(u64::from(self.len[i].max(1) - 1), u32::from(self.k))?;
            }
        }
        Ok(())
    }

    fn read(rd: &mut BitReader<'_>) -> Result<Self, StreamError> {
        let mut p = ProfileBlock::default();
        if !rd.bit()? {
            p.jerk = Some(rd.bits(32)? as u32);
        }
        let n = rd.eg(PHASE_COUNT_K)? + 1;
        if n > MAX_PHASES as u64 {
            return Err(StreamError::BadProfile);
        }
        p.n = n as u8;
        p.res = rd.bits(3)? as u8;
        p.k = rd.bits(4)? as u8;
        for i in 0..n as usize {
            p.dir[i] = if rd.bit()? {
                if rd.bit()? {
                    -1
                } else {
                    1
                }
            } else {
                0
            };
            if i + 1 < n as usize {
                let l = rd.eg(u32::from(p.k))?;
                if l >= u64::from(u32::MAX) {
                    return Err(StreamError::BadProfile);
                }
                p.len[i] = l as u32 + 1;
            }
        }
        Ok(p)
    }
}

/// Exp-Golomb order of a profile block's phase count − 1.
const PHASE_COUNT_K: u32 = 2;

impl Block {
    /// Order of the exp-Golomb code of coefficient `i` for continuity `r`.
    #[inline]
    pub fn order(&self, r: usize, i: usize) -> u32 {
        if i <= r {
            u32::from(self.k)
        } else {
            u32::from(self.kb).saturating_sub(decay_shift(self.kd, i - r - 1))
        }
    }

    /// The first coefficient after `i` whose order differs from `i`'s
    /// (`n` if none): a run that one order codes.
    #[inline]
    fn order_run_end(&self, r: usize, i: usize) -> usize {
        let n = usize::from(self.n);
        if i <= r {
            return (r + 1).min(n);
        }
        let k = self.order(r, i);
        if self.kd == 0 || k == 0 {
            return n;
        }
        (i + 1..n).find(|&j| self.order(r, j) != k).unwrap_or(n)
    }

    fn shape_code(&self, cont: Continuity) -> u8 {
        if self.n == 0 {
            0
        } else {
            self.n - cont.order() as u8
        }
    }

    /// Bits of everything but the coefficients.
    pub fn header_len(&self, cfg: &StreamConfig) -> u32 {
        let cont = cfg.cont;
        let code = self.shape_code(cont);
        let mut bits = u32::from(code) + u32::from(code < cfg.max_shape());
        if self.n > 0 {
            bits += u32::from(self.s) + u32::from(self.s < MAX_STEP_EXP) + 4;
            if usize::from(self.n) > cont.order() + 1 {
                bits += if cfg.wide { 6 } else { 3 };
            }
        }
        bits
    }

    /// Bits this block takes in a stream configured by `cfg`, in a row
    /// without a time law.
    pub fn bit_len(&self, cfg: &StreamConfig) -> u32 {
        self.bit_len_in(cfg, false)
    }

    /// Bits this block takes without a warp field if `law` (in a row with a
    /// time law, or predicted), not counting a prediction bit.
    pub fn bit_len_in(&self, cfg: &StreamConfig, law: bool) -> u32 {
        BitCounter::count(|c| self.write(cfg, law, c))
    }

    /// Appends the block to `w`; `law`: as in [`Self::bit_len_in`].
    pub(super) fn write(
        &self,
        cfg: &StreamConfig,
        law: bool,
        w: &mut impl BitSink,
    ) -> Result<(), BitError> {
        if cfg.profiles && !law {
            w.bit(self.profile.is_some())?;
            if let Some(p) = &self.profile {
                return p.write(w);
            }
        }
        let cont = cfg.cont;
        let r = cont.order();
        let code = self.shape_code(cont);
        w.ones(u32::from(code))?;
        if code < cfg.max_shape() {
            w.bit(false)?;
        }
        if self.n > 0 && cfg.atoms.is_some() {
            w.bit(self.atoms)?;
        }
        if self.n > 0 && cfg.warps && !law {
            w.bit(self.warp != 0)?;
            if self.warp != 0 {
                w.bits(u64::from(warp_code(self.warp)), 4)?;
            }
        }
        if self.n > 0 {
            w.ones(u32::from(self.s))?;
            if self.s < MAX_STEP_EXP {
                w.bit(false)?;
            }
            w.bits(u64::from(self.k), 4)?;
            if usize::from(self.n) > r + 1 {
                if cfg.wide {
                    w.bits(u64::from(self.kb), 4)?;
                    w.bits(u64::from(self.kd.min(MAX_DECAY)), 2)?;
                } else {
                    w.bits(u64::from(self.kb), 3)?;
                }
            }
            for (i, &z) in self.z[..usize::from(self.n)].iter().enumerate() {
                w.signed_eg(z, self.order(r, i))?;
            }
        }
        Ok(())
    }

    #[cfg(test)]
    pub(super) fn read(
        cfg: &StreamConfig,
        law: bool,
        rd: &mut BitReader<'_>,
    ) -> Result<Self, StreamError> {
        let mut b = Block::default();
        Self::read_into(cfg, law, rd, &mut b, true)?;
        Ok(b)
    }

    /// Reads a block into `b`: all of it but the coefficients past `n`, and
    /// without `coefs` not its coefficients either (they are checked and
    /// skipped, with the same errors: a reader that only checks a row, or
    /// needs other joints' blocks, spends a few instructions per code
    /// instead of decoding it).
    pub(super) fn read_into(
        cfg: &StreamConfig,
        law: bool,
        rd: &mut BitReader<'_>,
        b: &mut Block,
        coefs: bool,
    ) -> Result<(), StreamError> {
        let cont = cfg.cont;
        let r = cont.order();
        // Every field but the coefficients past `n`, which nothing reads
        // (a fresh block has them zero: `Row::read`); clearing all fifteen
        // would cost a reader that decodes many rows more than the reading.
        b.n = 0;
        b.s = 0;
        b.k = 0;
        b.kb = 0;
        b.kd = 0;
        b.atoms = false;
        b.warp = 0;
        b.pred = false;
        b.profile = None;
        if cfg.profiles && !law && rd.bit()? {
            b.profile = Some(ProfileBlock::read(rd)?);
            return Ok(());
        }
        let code = rd.unary(u32::from(cfg.max_shape()))? as u8;
        if code > 0 {
            b.n = code + r as u8;
            if cfg.atoms.is_some() {
                b.atoms = rd.bit()?;
                if b.atoms && usize::from(code) > 1 + MAX_ATOMS {
                    return Err(StreamError::NoAtoms(cfg.atoms));
                }
            }
            if cfg.warps && !law && rd.bit()? {
                let c = rd.bits(4)? as u8;
                // Every 4-bit code is a warp.
                b.warp = warp_from_code(c).unwrap_or(0);
            }
            b.s = rd.unary(u32::from(MAX_STEP_EXP))? as u8;
            b.k = rd.bits(4)? as u8;
            if usize::from(b.n) > r + 1 {
                if cfg.wide {
                    b.kb = rd.bits(4)? as u8;
                    b.kd = rd.bits(2)? as u8;
                } else {
                    b.kb = rd.bits(3)? as u8;
                }
            }
            let n = usize::from(b.n);
            let mut i = 0;
            // Run by run of one order (the end-point terms, then the
            // bubbles: one run, or one per order a decay steps through).
            while i < n {
                let k = b.order(r, i);
                let run = b.order_run_end(r, i);
                if !coefs {
                    // Skipped; a code of at most 32 bits is below 2³², in
                    // range.
                    i += rd.skip_eg_run(k, run - i);
                    if i == run {
                        continue;
                    }
                    // A code longer than 32 bits (or past the end): read
                    // it, with its errors.
                    b.z[i] = coefficient(rd, k)?;
                    i += 1;
                    continue;
                }
                for z in &mut b.z[i..run] {
                    *z = coefficient(rd, k)?;
                }
                i = run;
            }
        }
        Ok(())
    }
}

/// One coefficient of order `k`, in range.
#[inline]
fn coefficient(rd: &mut BitReader<'_>, k: u32) -> Result<i64, StreamError> {
    let z = rd.signed_eg(k)?;
    if z.unsigned_abs() > MAX_COEF_MAGNITUDE as u64 {
        return Err(StreamError::CoefficientRange);
    }
    Ok(z)
}

/// How far the order of bubble `m` (0 for the first) falls below `kb` for
/// decay code `kd` ([`Block::kd`]): ⌊m·d⌋ with d = 0, ¼, ½, 1.
#[inline]
pub fn decay_shift(kd: u8, m: usize) -> u32 {
    let quarters: usize = match kd {
        0 => 0,
        1 => 1,
        2 => 2,
        _ => 4,
    };
    // m ≤ 20: no overflow.
    ((m * quarters) >> 2) as u32
}

/// The 4-bit code of warp `k` (±1 ..= ±8): 0..=6 for −7..=−1, 7..=13 for
/// 1..=7, 14 for −8, 15 for 8.
pub(super) fn warp_code(k: i8) -> u8 {
    match k.clamp(-MAX_WARP, MAX_WARP) {
        -8 => 14,
        8 => 15,
        k if k < 0 => (k + 7) as u8,
        k => (k + 6) as u8,
    }
}

pub(super) fn warp_from_code(c: u8) -> Option<i8> {
    match c {
        0..=6 => Some(c as i8 - 7),
        7..=13 => Some(c as i8 - 6),
        14 => Some(-8),
        15 => Some(8),
        _ => None,
    }
}
