//! Rows: one segment (a span and a [`Block`]) for each joint whose
//! current segment ends earliest ([`Schedule`] says which), and the span
//! codes.

use super::law::{read_law, write_law};
use super::{Block, StreamConfig, StreamError, MAX_JOINTS, MAX_ROW_TICKS};
use crate::bits::{BitCounter, BitError, BitReader, BitSink};
use crate::poly::Law;

/// One row: a span and a block for each member joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Row {
    /// The joints this row carries (bit `j` for joint `j`): those whose
    /// segments end at the row's start ([`Schedule::members`]). Implied by
    /// the stream, not coded.
    pub members: u8,
    /// Each member's segment span \[ticks\], 1 ..= [`MAX_ROW_TICKS`];
    /// entries of other joints are unused.
    pub ticks: [u32; MAX_JOINTS],
    /// Each member's block; entries of other joints are unused.
    pub blocks: [Block; MAX_JOINTS],
    /// A time law that every member's block with coefficients runs on
    /// (instead of a warp of its own). Only in streams with laws.
    pub law: Option<Law>,
}

impl Default for Row {
    /// Every joint a member, one tick each, holding.
    fn default() -> Self {
        Self {
            members: u8::MAX,
            ticks: [1; MAX_JOINTS],
            blocks: [Block::default(); MAX_JOINTS],
            law: None,
        }
    }
}

impl Row {
    /// Whether member `j`'s block carries a prediction bit: every predictor
    /// of `j` is a member with `j`'s span and coefficients, all with one
    /// warp (blocks of members before `j` decide it).
    pub fn predictable(&self, cfg: &StreamConfig, j: usize) -> bool {
        let preds = cfg.pred.of(j);
        if preds == 0 || preds & !self.members != 0 {
            return false;
        }
        let mut warp = None;
        member_iter(preds, cfg.joints).all(|m| {
            let b = &self.blocks[m];
            let same = warp.is_none_or(|w| w == b.warp);
            warp = Some(b.warp);
            self.ticks[m] == self.ticks[j] && b.n > 0 && same
        })
    }

    /// Bits of member `j`'s block in this row (with its prediction bit).
    pub fn block_len(&self, cfg: &StreamConfig, j: usize) -> u32 {
        let b = &self.blocks[j];
        let pbit = self.predictable(cfg, j);
        let law = cfg.laws && self.law.is_some();
        u32::from(pbit) + b.bit_len_in(cfg, law || (pbit && b.pred))
    }

    /// Bits this row takes.
    pub fn bit_len(&self, cfg: &StreamConfig) -> u32 {
        BitCounter::count(|c| self.write(cfg, c))
    }

    /// Appends the row to `w`.
    pub fn write(&self, cfg: &StreamConfig, w: &mut impl BitSink) -> Result<(), BitError> {
        let mut prev = None;
        let law = cfg.laws && self.law.is_some();
        if cfg.laws {
            write_law(self.law.as_ref(), w)?;
        }
        for j in member_iter(self.members, cfg.joints) {
            let t = self.ticks[j];
            write_span(cfg, t, prev, w)?;
            let b = &self.blocks[j];
            let pbit = self.predictable(cfg, j);
            if pbit {
                w.bit(b.pred)?;
            }
            b.write(cfg, law || (pbit && b.pred), w)?;
            prev = Some(t);
        }
        Ok(())
    }

    /// Reads one row that carries the joints `members` (from [`Schedule::members`]).
    pub fn read(
        cfg: &StreamConfig,
        members: u8,
        r: &mut BitReader<'_>,
    ) -> Result<Self, StreamError> {
        let mut row = Row::default();
        Self::read_into(cfg, members, r, &mut row)?;
        Ok(row)
    }

    /// [`Self::read`] into `row`, which is overwritten for the members only
    /// (the entries of other joints, and coefficients past a block's `n`,
    /// keep what they held, as a row's unused entries may): a reader that
    /// reads many rows keeps one.
    pub fn read_into(
        cfg: &StreamConfig,
        members: u8,
        r: &mut BitReader<'_>,
        row: &mut Row,
    ) -> Result<(), StreamError> {
        Self::read_some_into(cfg, members, r, row, u8::MAX)
    }

    /// [`Self::read_into`] with the coefficients of the joints in `coefs`
    /// only (bit `j`: joint `j`; see [`Predictors::needs`](super::Predictors::needs)):
    /// the other members' coefficients are checked and skipped, with the
    /// same errors, and their `z` keep what they held. A joint's decoder
    /// needs its own block and its predictors'; a frame check none.
    pub fn read_some_into(
        cfg: &StreamConfig,
        members: u8,
        r: &mut BitReader<'_>,
        row: &mut Row,
        coefs: u8,
    ) -> Result<(), StreamError> {
        row.members = members;
        row.law = if cfg.laws { read_law(cfg, r)? } else { None };
        let law = row.law.is_some();
        let mut prev: Option<u32> = None;
        for j in member_iter(members, cfg.joints) {
            let same = match prev {
                Some(_) => !r.bit()?,
                None => false,
            };
            let t = match prev {
                Some(p) if same => p,
                _ => {
                    let t = r.eg(u32::from(cfg.span_k))? + 1;
                    if t > u64::from(MAX_ROW_TICKS) {
                        return Err(StreamError::BadDuration(t));
                    }
                    t as u32
                }
            };
            row.ticks[j] = t;
            let pred = row.predictable(cfg, j) && r.bit()?;
            Block::read_into(cfg, law || pred, r, &mut row.blocks[j], coefs >> j & 1 == 1)?;
            row.blocks[j].pred = pred;
            if row.blocks[j].profile.is_some_and(|p| !p.fits(t)) {
                return Err(StreamError::BadProfile);
            }
            prev = Some(t);
        }
        Ok(())
    }
}

/// Bits of a member's span: the first member's is exp-Golomb coded; each
/// later one is a flag (`0`: same as the previous member's) and, if
/// different, the code.
pub fn span_len(cfg: &StreamConfig, ticks: u32, prev: Option<u32>) -> u32 {
    BitCounter::count(|c| write_span(cfg, ticks, prev, c))
}

/// Appends a member's span (after the previous member's `prev`) to `w`.
fn write_span(
    cfg: &StreamConfig,
    ticks: u32,
    prev: Option<u32>,
    w: &mut impl BitSink,
) -> Result<(), BitError> {
    let code = u64::from(ticks.saturating_sub(1));
    match prev {
        Some(p) if p == ticks => w.bit(false),
        Some(_) => {
            w.bit(true)?;
            w.eg(code, u32::from(cfg.span_k))
        }
        None => w.eg(code, u32::from(cfg.span_k)),
    }
}

/// Which joint's segment ends when: the decoder state that says which joints
/// the next row carries. Integer ticks only, so master and joints agree
/// exactly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Schedule {
    end: [u64; MAX_JOINTS],
    joints: u8,
}

impl Schedule {
    /// Every joint at tick 0.
    pub fn new(joints: u8) -> Self {
        Self {
            end: [0; MAX_JOINTS],
            joints: joints.min(MAX_JOINTS as u8),
        }
    }

    /// The tick at which joint `j`'s last segment ends.
    pub fn end(&self, j: usize) -> u64 {
        self.end[j]
    }

    /// The tick the next row starts at: the earliest end.
    pub fn start(&self) -> u64 {
        self.end[..usize::from(self.joints)]
            .iter()
            .copied()
            .min()
            .unwrap_or(0)
    }

    /// The latest end: where the stream has been decoded to for every joint.
    pub fn horizon(&self) -> u64 {
        self.end[..usize::from(self.joints)]
            .iter()
            .copied()
            .max()
            .unwrap_or(0)
    }

    /// The joints the next row carries (bit `j`): those ending at [`Self::start`].
    pub fn members(&self) -> u8 {
        // One pass: the earliest end so far and the joints at it.
        let mut min = u64::MAX;
        let mut m = 0u8;
        for (j, &e) in self.end[..usize::from(self.joints)].iter().enumerate() {
            if e < min {
                (min, m) = (e, 1 << j);
            } else if e == min {
                m |= 1 << j;
            }
        }
        m
    }

    /// Advances the members of `row` by their spans.
    pub fn advance(&mut self, row: &Row) {
        for j in member_iter(row.members, self.joints) {
            self.end[j] += u64::from(row.ticks[j]);
        }
    }
}

/// Joint indices `j < joints` with bit `j` set in `members`, ascending.
pub fn member_iter(members: u8, joints: u8) -> impl Iterator<Item = usize> {
    (0..usize::from(joints.min(MAX_JOINTS as u8))).filter(move |&j| members & (1 << j) != 0)
}
