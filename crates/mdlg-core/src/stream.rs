//! The MDLg segment stream: what travels from the master to the joints, as a
//! bit-exact record format (specified in `docs/wire-format.md`, §Segment stream).
//!
//! A stream is one [`StartRecord`] (configuration and initial positions),
//! then [`Row`]s. Every joint has its own chain of segments, each with its
//! own span. A row carries one segment (a span and a [`Block`] of quantised
//! coefficients) for exactly the joints whose current segments end earliest,
//! that is, at the row's start. Which joints those are follows from the spans
//! already decoded ([`Schedule`]), so a row sends no joint mask and a joint
//! can switch whenever its own motion does. Joints that do share a knot pay
//! one bit for it: a member's span may be coded as "same as the previous
//! member's". All integers are exp-Golomb coded (see [`crate::bits`]).
//!
//! A row may also carry a shared time law ([`Row::law`], streams with
//! laws) that every member's polynomial runs on, and a joint declared as
//! predicted ([`Predictors`]) may code its block as a residual on a ±1 sum
//! of earlier members' blocks.
//!
//! Decoding is strict and allocation-free: every field is range-checked and
//! an error names the field; nothing panics on any input.
//! [`StreamDecoder`] turns rows into [`Segment`]s, carrying each joint's end
//! state into its next segment: that carry is what makes the reference
//! continuous at the joint.

use crate::bits::{seg_len, BitError, BitReader, BitWriter};
use crate::poly::{Continuity, Law, Segment, State, LAW_SPEED_UNIT, MAX_BUBBLES, MAX_COEFS};

/// Most joints in one stream.
pub const MAX_JOINTS: usize = 8;
/// Largest step exponent `s` (step = Q·2^−s).
pub const MAX_STEP_EXP: u8 = 7;
/// Largest exp-Golomb order of a block's coefficients.
pub const MAX_GOLOMB: u8 = 7;
/// Largest row duration \[ticks\].
pub const MAX_ROW_TICKS: u32 = 1 << 20;
/// Most bits in one row (128 bytes: a joint's reader buffers at most this
/// much of an unfinished row, which spans at most three segment frames).
/// The encoder never emits a longer row. Plain rows gain little from more
/// room (1920 instead of 480 bits was tried with `mdlg encode --json` on
/// `mdlg gen` trajectories: from 6 % more to 2 % fewer wire bits), but a
/// row with a time law carries a whole move of every joint (the paper's
/// circle: 691 bits), so rows may be 1024 bits long.
pub const MAX_ROW_BITS: u32 = 1024;
/// Bound on any coded coefficient magnitude (keeps decoded values finite and exact in f64).
pub const MAX_COEF_MAGNITUDE: i64 = 1 << 40;

/// Stream-level decoding errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum StreamError {
    /// Truncated or over-long code.
    #[error("bit stream: {0}")]
    Bits(#[from] BitError),
    /// Continuity code 3 is reserved.
    #[error("unknown continuity code {0}")]
    BadContinuity(u8),
    /// Row duration 0 or above [`MAX_ROW_TICKS`].
    #[error("row duration {0} ticks out of range")]
    BadDuration(u64),
    /// Tick period 0 or above 1 s.
    #[error("tick period {0} µs out of range")]
    BadTick(u64),
    /// A coefficient beyond [`MAX_COEF_MAGNITUDE`].
    #[error("coefficient magnitude out of range")]
    CoefficientRange,
    /// The row's joint count does not match the decoder's.
    #[error("stream has {found} joints, decoder holds {expected}")]
    JointCount {
        /// Joints the decoder was configured for.
        expected: usize,
        /// Joints in the stream.
        found: usize,
    },
    /// A row arrived before the start record.
    #[error("row before start record")]
    NotStarted,
    /// A malformed learned-atoms alphabet.
    #[error("malformed learned atoms")]
    BadAtoms,
    /// A block uses learned atoms the decoder does not hold (or holds for
    /// another tag or continuity).
    #[error("block uses learned atoms {0:?} that the decoder does not hold")]
    NoAtoms(Option<u8>),
    /// The row's joints are not those whose segments end at its start.
    #[error("row carries joints {found:#04x}, the schedule expects {expected:#04x}")]
    Members {
        /// Joints (bit j) the decoder's schedule expects.
        expected: u8,
        /// Joints the row carries.
        found: u8,
    },
    /// A time law out of range, or one in a C2 stream (a law's
    /// acceleration jumps at its knots).
    #[error("time law out of range or not allowed")]
    BadLaw,
    /// A malformed predictor table in the start record.
    #[error("malformed joint predictors")]
    BadPredictor,
}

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
    /// The tag of the learned atoms ([`LearnedAtoms`]) the stream's blocks
    /// may use, sent beforehand as setup traffic; `None`: bubbles only (and
    /// no per-block atom flag).
    pub atoms: Option<u8>,
    /// Blocks may carry a time warp ([`Block::warp`]); `false`: no per-block
    /// warp flag.
    pub warps: bool,
    /// Rows may carry a shared time law ([`Row::law`]); `false`: no per-row
    /// law flag. Only under C0 and C1.
    pub laws: bool,
    /// Which joints' blocks may be predicted from earlier joints' in the
    /// same row ([`Predictors`]).
    pub pred: Predictors,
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

    fn bit_len(&self, joints: u8) -> u32 {
        1 + if self.any() {
            (1..usize::from(joints))
                .map(|j| 1 + if self.of(j) != 0 { 2 * j as u32 } else { 0 })
                .sum::<u32>()
        } else {
            0
        }
    }

    fn write(&self, joints: u8, w: &mut BitWriter<'_>) -> Result<(), BitError> {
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

    fn read(joints: u8, r: &mut BitReader<'_>) -> Result<Self, StreamError> {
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

/// Largest |warp step| of a block: warps are `k/8`, |k| ≤ 8.
pub const MAX_WARP: i8 = 8;

/// Most learned atoms in one alphabet.
pub const MAX_ATOMS: usize = 4;

/// Setup content code of a learned-atoms alphabet ([`LearnedAtoms::to_bytes`]).
pub const SETUP_LEARNED_ATOMS: u8 = 2;

/// Learned atoms: fixed combinations of the bubble basis, learned from
/// trajectories (principal shapes of the bubble parts of their segments)
/// and sent once as setup traffic. An atom block carries one coefficient
/// per atom used instead of one per bubble. Because an atom is a sum of
/// bubbles it vanishes at both ends to the stream's continuity order, so
/// continuity holds exactly as for bubble blocks, and the joint evaluates
/// it with the same polynomial code.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearnedAtoms {
    /// Tag that the start record names.
    pub tag: u8,
    /// Continuity order (0, 1, 2) the atoms belong to: bubbles depend on it.
    pub r: u8,
    /// Atoms in the alphabet, 1 ..= [`MAX_ATOMS`].
    pub k: u8,
    /// Bubble coefficients of each atom (values exactly representable as f32).
    pub coef: [[f64; MAX_BUBBLES]; MAX_ATOMS],
}

impl LearnedAtoms {
    /// Bytes of the serialised alphabet.
    pub const fn byte_len(k: usize) -> usize {
        4 + 4 * k * MAX_BUBBLES
    }

    /// Bytes of the largest alphabet ([`MAX_ATOMS`] atoms): the buffer a
    /// joint needs for the setup transfer.
    pub const MAX_BYTES: usize = Self::byte_len(MAX_ATOMS);

    /// Serialises: `tag, r, k, MAX_BUBBLES`, then `k × MAX_BUBBLES` f32
    /// little-endian. Returns the bytes written, or `None` if `out` is short.
    pub fn to_bytes(&self, out: &mut [u8]) -> Option<usize> {
        let k = usize::from(self.k).min(MAX_ATOMS);
        let n = Self::byte_len(k);
        if out.len() < n {
            return None;
        }
        out[..4].copy_from_slice(&[self.tag, self.r, k as u8, MAX_BUBBLES as u8]);
        for (m, a) in self.coef[..k].iter().enumerate() {
            for (i, &v) in a.iter().enumerate() {
                let o = 4 + 4 * (m * MAX_BUBBLES + i);
                out[o..o + 4].copy_from_slice(&(v as f32).to_le_bytes());
            }
        }
        Some(n)
    }

    /// Parses [`Self::to_bytes`]'s layout strictly: exact length, known
    /// continuity, 1 ..= [`MAX_ATOMS`] atoms, finite values of magnitude
    /// ≤ 2²⁰.
    pub fn from_bytes(b: &[u8]) -> Result<Self, StreamError> {
        if b.len() < 4 {
            return Err(StreamError::BadAtoms);
        }
        let (tag, r, k, nb) = (b[0], b[1], b[2], b[3]);
        let ku = usize::from(k);
        if r > 2 || ku == 0 || ku > MAX_ATOMS || usize::from(nb) != MAX_BUBBLES {
            return Err(StreamError::BadAtoms);
        }
        if b.len() != Self::byte_len(ku) {
            return Err(StreamError::BadAtoms);
        }
        let mut coef = [[0.0; MAX_BUBBLES]; MAX_ATOMS];
        for (m, a) in coef[..ku].iter_mut().enumerate() {
            for (i, v) in a.iter_mut().enumerate() {
                let o = 4 + 4 * (m * MAX_BUBBLES + i);
                let x = f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
                if !x.is_finite() || x.abs() > 1048576.0 {
                    return Err(StreamError::BadAtoms);
                }
                *v = f64::from(x);
            }
        }
        Ok(Self { tag, r, k, coef })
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
}

/// `2^e` exactly.
pub fn pow2(e: i32) -> f64 {
    let mut v = 1.0;
    if e >= 0 {
        for _ in 0..e {
            v *= 2.0;
        }
    } else {
        for _ in 0..(-e) {
            v *= 0.5;
        }
    }
    v
}

/// Configuration plus each joint's start position (in units of Q). The
/// joints start at rest: velocity and acceleration 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StartRecord {
    /// The configuration.
    pub config: StreamConfig,
    /// Start positions in units of `Q`; entries past `joints` are 0.
    pub p0: [i64; MAX_JOINTS],
}

/// One joint's coefficients in a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Block {
    /// Coefficients: 0 (the inherited extrapolation alone), or
    /// `r + 1 + bubbles` with bubbles ≤ [`MAX_BUBBLES`].
    pub n: u8,
    /// Step exponent: step = `Q·2^−s`, 0 ..= [`MAX_STEP_EXP`].
    pub s: u8,
    /// Exp-Golomb order of the end-point coefficients, 0 ..= 15.
    pub k: u8,
    /// Exp-Golomb order of the bubble coefficients, 0 ..= [`MAX_GOLOMB`].
    pub kb: u8,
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
    /// earlier joints ([`Predictors`]); then no warp field (the
    /// predictors' warp or law applies), and `n` may be 0.
    pub pred: bool,
}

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
        let s = self.start();
        (0..usize::from(self.joints))
            .filter(|&j| self.end[j] == s)
            .fold(0, |m, j| m | 1 << j)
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

const TICK_US_K: u32 = 8;

impl Block {
    /// Order of the exp-Golomb code of coefficient `i` for continuity `r`.
    #[inline]
    pub fn order(&self, r: usize, i: usize) -> u32 {
        u32::from(if i <= r { self.k } else { self.kb })
    }

    fn shape_code(&self, cont: Continuity) -> u8 {
        if self.n == 0 {
            0
        } else {
            self.n - cont.order() as u8
        }
    }

    /// Bits of everything but the coefficients.
    pub fn header_len(&self, cont: Continuity) -> u32 {
        let code = self.shape_code(cont);
        let mut bits = u32::from(code) + u32::from(code < 1 + MAX_BUBBLES as u8);
        if self.n > 0 {
            bits += u32::from(self.s) + u32::from(self.s < MAX_STEP_EXP) + 4;
            if usize::from(self.n) > cont.order() + 1 {
                bits += 3;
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
        let cont = cfg.cont;
        let r = cont.order();
        self.header_len(cont)
            + u32::from(self.n > 0 && cfg.atoms.is_some())
            + if self.n > 0 && cfg.warps && !law {
                1 + if self.warp != 0 { 4 } else { 0 }
            } else {
                0
            }
            + self.z[..usize::from(self.n)]
                .iter()
                .enumerate()
                .map(|(i, &z)| seg_len(z, self.order(r, i)))
                .sum::<u32>()
    }

    fn write(&self, cfg: &StreamConfig, law: bool, w: &mut BitWriter<'_>) -> Result<(), BitError> {
        let cont = cfg.cont;
        let r = cont.order();
        let code = self.shape_code(cont);
        for _ in 0..code {
            w.bit(true)?;
        }
        if code < 1 + MAX_BUBBLES as u8 {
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
            for _ in 0..self.s {
                w.bit(true)?;
            }
            if self.s < MAX_STEP_EXP {
                w.bit(false)?;
            }
            w.bits(u64::from(self.k), 4)?;
            if usize::from(self.n) > r + 1 {
                w.bits(u64::from(self.kb), 3)?;
            }
            for (i, &z) in self.z[..usize::from(self.n)].iter().enumerate() {
                w.seg(z, self.order(r, i))?;
            }
        }
        Ok(())
    }

    fn read(cfg: &StreamConfig, law: bool, rd: &mut BitReader<'_>) -> Result<Self, StreamError> {
        let cont = cfg.cont;
        let r = cont.order();
        let mut code = 0u8;
        while code < 1 + MAX_BUBBLES as u8 && rd.bit()? {
            code += 1;
        }
        let mut b = Block::default();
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
            while b.s < MAX_STEP_EXP && rd.bit()? {
                b.s += 1;
            }
            b.k = rd.bits(4)? as u8;
            if usize::from(b.n) > r + 1 {
                b.kb = rd.bits(3)? as u8;
            }
            for i in 0..usize::from(b.n) {
                let z = rd.seg(b.order(r, i))?;
                if z.unsigned_abs() > MAX_COEF_MAGNITUDE as u64 {
                    return Err(StreamError::CoefficientRange);
                }
                b.z[i] = z;
            }
        }
        Ok(b)
    }
}

/// The 4-bit code of warp `k` (±1 ..= ±8): 0..=6 for −7..=−1, 7..=13 for
/// 1..=7, 14 for −8, 15 for 8.
fn warp_code(k: i8) -> u8 {
    match k.clamp(-MAX_WARP, MAX_WARP) {
        -8 => 14,
        8 => 15,
        k if k < 0 => (k + 7) as u8,
        k => (k + 6) as u8,
    }
}

fn warp_from_code(c: u8) -> Option<i8> {
    match c {
        0..=6 => Some(c as i8 - 7),
        7..=13 => Some(c as i8 - 6),
        14 => Some(-8),
        15 => Some(8),
        _ => None,
    }
}

/// Bits of a member's span: the first member's is exp-Golomb coded; each
/// later one is a flag (`0`: same as the previous member's) and, if
/// different, the code.
pub fn span_len(cfg: &StreamConfig, ticks: u32, prev: Option<u32>) -> u32 {
    let code = crate::bits::eg_len(u64::from(ticks.saturating_sub(1)), u32::from(cfg.span_k));
    match prev {
        None => code,
        Some(p) if p == ticks => 1,
        Some(_) => 1 + code,
    }
}

/// Exp-Golomb order of a law's end speeds.
const LAW_SPEED_K: u32 = 6;
/// Bits of a law's knot fields.
const LAW_KNOT_BITS: u32 = 12;

/// Bits of a row's law field in a stream with laws: the flag, and the law.
pub fn law_len(law: Option<&Law>) -> u32 {
    1 + law.map_or(0, |l| {
        2 * LAW_KNOT_BITS
            + if l.ta > 0 {
                crate::bits::eg_len(u64::from(l.s0), LAW_SPEED_K)
            } else {
                0
            }
            + if l.te > 0 {
                crate::bits::eg_len(u64::from(l.s1), LAW_SPEED_K)
            } else {
                0
            }
    })
}

fn write_law(law: Option<&Law>, w: &mut BitWriter<'_>) -> Result<(), BitError> {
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

fn read_law(cfg: &StreamConfig, r: &mut BitReader<'_>) -> Result<Option<Law>, StreamError> {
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
        let mut prev = None;
        let mut bits = if cfg.laws {
            law_len(self.law.as_ref())
        } else {
            0
        };
        for j in member_iter(self.members, cfg.joints) {
            bits += span_len(cfg, self.ticks[j], prev) + self.block_len(cfg, j);
            prev = Some(self.ticks[j]);
        }
        bits
    }

    /// Appends the row to `w`.
    pub fn write(&self, cfg: &StreamConfig, w: &mut BitWriter<'_>) -> Result<(), BitError> {
        let mut prev = None;
        let law = cfg.laws && self.law.is_some();
        if cfg.laws {
            write_law(self.law.as_ref(), w)?;
        }
        for j in member_iter(self.members, cfg.joints) {
            let t = self.ticks[j];
            match prev {
                Some(p) if p == t => w.bit(false)?,
                Some(_) => {
                    w.bit(true)?;
                    w.eg(u64::from(t.saturating_sub(1)), u32::from(cfg.span_k))?;
                }
                None => w.eg(u64::from(t.saturating_sub(1)), u32::from(cfg.span_k))?,
            }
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
        let mut row = Row {
            members,
            ..Row::default()
        };
        if cfg.laws {
            row.law = read_law(cfg, r)?;
        }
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
            row.blocks[j] = Block::read(cfg, law || pred, r)?;
            row.blocks[j].pred = pred;
            prev = Some(t);
        }
        Ok(row)
    }
}

impl StartRecord {
    fn p0_k(z: i64) -> u32 {
        // The order that makes this value's code shortest.
        (0..32u32).min_by_key(|&k| seg_len(z, k)).unwrap_or(0)
    }

    /// Bits this record takes.
    pub fn bit_len(&self) -> u32 {
        let c = &self.config;
        2 + 3
            + 7
            + 4
            + 1
            + 1
            + 1
            + c.pred.bit_len(c.joints)
            + if c.atoms.is_some() { 8 } else { 0 }
            + crate::bits::eg_len(u64::from(c.tick_us - 1), TICK_US_K)
            + self.p0[..usize::from(c.joints)]
                .iter()
                .map(|&z| 5 + seg_len(z, Self::p0_k(z)))
                .sum::<u32>()
    }

    /// Appends the record to `w`.
    pub fn write(&self, w: &mut BitWriter<'_>) -> Result<(), BitError> {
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
            w.seg(z, k)?;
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
            *z = r.seg(k)?;
            if z.unsigned_abs() > MAX_COEF_MAGNITUDE as u64 {
                return Err(StreamError::CoefficientRange);
            }
        }
        Ok(Self { config, p0 })
    }
}

/// Builds the segment a block describes, from the joint's current state.
/// An atom block's terms are expanded into bubble coefficients with
/// `atoms` (the caller checks that it holds the stream's atoms; without
/// them an atom block's terms count as zero). `law` is the row's time law
/// (ignored in streams without laws).
pub fn block_segment(
    cfg: &StreamConfig,
    b: &Block,
    atoms: Option<&LearnedAtoms>,
    law: Option<&Law>,
    (t0, dur): (f64, f64),
    start: State,
) -> Segment {
    let mut seg = Segment::hold(t0, dur, start, cfg.cont);
    let law = law.filter(|_| cfg.laws && b.n > 0);
    if let Some(l) = law {
        seg.law = Some(*l);
    } else if b.n > 0 && cfg.warps {
        seg.warp = f64::from(b.warp.clamp(-MAX_WARP, MAX_WARP)) / 8.0;
    }
    let step = cfg.step(b.s);
    let n = usize::from(b.n).min(MAX_COEFS);
    let r = cfg.cont.order();
    if b.atoms && n > r + 1 {
        for i in 0..=r {
            seg.c[i] = b.z[i] as f64 * step;
        }
        seg.n = r + 1;
        if let Some(a) = atoms {
            let m = (n - r - 1).min(usize::from(a.k));
            for (ai, &z) in a.coef[..m].iter().zip(&b.z[r + 1..]) {
                let zq = z as f64 * step;
                for (i, &v) in ai.iter().enumerate() {
                    seg.c[r + 1 + i] += zq * v;
                }
            }
            seg.n = r + 1 + MAX_BUBBLES;
        }
        return seg;
    }
    seg.n = n;
    for i in 0..seg.n {
        seg.c[i] = b.z[i] as f64 * step;
    }
    seg
}

/// Adds joint `j`'s prediction to its segment: the weighted coefficients
/// of its predictors' segments `segs[m]` (this row's), on their warp or law.
pub fn predict(seg: &mut Segment, pred: &Predictors, j: usize, segs: &[Segment]) {
    let mut first = true;
    for m in member_iter(pred.of(j), MAX_JOINTS as u8) {
        let (w, sm) = (pred.weight(j, m), &segs[m]);
        if first {
            seg.warp = sm.warp;
            seg.law = sm.law;
            first = false;
        }
        let n = sm.n.min(MAX_COEFS);
        for i in 0..n {
            seg.c[i] += w * sm.c[i];
        }
        seg.n = seg.n.max(n);
    }
}

/// The atoms a row of a stream with configuration `cfg` is decoded with:
/// `atoms` if they are the stream's (its tag and continuity), else none;
/// an error if a block of the row needs atoms that are not there
/// ([`StreamError::NoAtoms`]). A joint checks a whole frame's rows with it
/// before it accepts any of them.
pub fn usable_atoms<'a>(
    cfg: &StreamConfig,
    row: &Row,
    atoms: Option<&'a LearnedAtoms>,
) -> Result<Option<&'a LearnedAtoms>, StreamError> {
    let atoms = atoms.filter(|a| Some(a.tag) == cfg.atoms && usize::from(a.r) == cfg.cont.order());
    let r = cfg.cont.order();
    for j in member_iter(row.members, cfg.joints) {
        let b = &row.blocks[j];
        if b.atoms && atoms.is_none_or(|a| usize::from(b.n) > r + 1 + usize::from(a.k)) {
            return Err(StreamError::NoAtoms(cfg.atoms));
        }
    }
    Ok(atoms)
}

/// Turns a start record and rows into each joint's segments, carrying end
/// states from segment to segment. Allocation-free.
#[derive(Debug, Clone)]
pub struct StreamDecoder {
    cfg: Option<StreamConfig>,
    state: [State; MAX_JOINTS],
    sched: Schedule,
    t0: f64,
}

impl StreamDecoder {
    /// A decoder whose stream starts at time `t0` \[s\].
    pub fn new(t0: f64) -> Self {
        Self {
            cfg: None,
            state: [State::default(); MAX_JOINTS],
            sched: Schedule::default(),
            t0,
        }
    }

    /// The configuration, once started.
    pub fn config(&self) -> Option<&StreamConfig> {
        self.cfg.as_ref()
    }

    /// Applies the start record.
    pub fn start(&mut self, s: &StartRecord) {
        self.cfg = Some(s.config);
        let q = s.config.unit();
        for (st, &z) in self.state.iter_mut().zip(&s.p0) {
            *st = State {
                p: z as f64 * q,
                v: 0.0,
                a: 0.0,
            };
        }
        self.sched = Schedule::new(s.config.joints);
    }

    /// Which joint's segment ends when.
    pub fn schedule(&self) -> &Schedule {
        &self.sched
    }

    /// Time at which the next row starts \[s\].
    pub fn next_start(&self) -> f64 {
        self.time(self.sched.start())
    }

    /// Stream time of `tick` \[s\].
    pub fn time(&self, tick: u64) -> f64 {
        match self.cfg {
            Some(c) => self.t0 + tick as f64 * c.tick(),
            None => self.t0,
        }
    }

    /// Each joint's current state (the end of its last segment).
    pub fn states(&self) -> &[State] {
        let n = self.cfg.map_or(0, |c| usize::from(c.joints));
        &self.state[..n]
    }

    /// Applies a row: writes each member joint's segment into `out[j]`
    /// (other entries are left alone) and advances those joints to their
    /// segments' end states. Returns the row's members. A row with atom
    /// blocks is refused ([`StreamError::NoAtoms`]): see [`Self::row_with`].
    pub fn row(&mut self, row: &Row, out: &mut [Segment]) -> Result<u8, StreamError> {
        self.row_with(row, None, out)
    }

    /// [`Self::row`] for a stream that may use learned atoms: `atoms` are the
    /// ones the joint received (caller-owned; they must carry the tag the
    /// start record names and the stream's continuity).
    pub fn row_with(
        &mut self,
        row: &Row,
        atoms: Option<&LearnedAtoms>,
        out: &mut [Segment],
    ) -> Result<u8, StreamError> {
        let cfg = self.cfg.ok_or(StreamError::NotStarted)?;
        let n = usize::from(cfg.joints);
        if out.len() < n {
            return Err(StreamError::JointCount {
                expected: out.len(),
                found: n,
            });
        }
        let expected = self.sched.members();
        if row.members != expected {
            return Err(StreamError::Members {
                expected,
                found: row.members,
            });
        }
        let atoms = usable_atoms(&cfg, row, atoms)?;
        for j in member_iter(row.members, cfg.joints) {
            let a = self.sched.end(j);
            let (t0, t1) = (self.time(a), self.time(a + u64::from(row.ticks[j])));
            let mut seg = block_segment(
                &cfg,
                &row.blocks[j],
                atoms,
                row.law.as_ref(),
                (t0, t1 - t0),
                self.state[j],
            );
            if row.blocks[j].pred && row.predictable(&cfg, j) {
                // The predictors are earlier members: decoded just now.
                predict(&mut seg, &cfg.pred, j, out);
            }
            self.state[j] = seg.end_state();
            out[j] = seg;
        }
        self.sched.advance(row);
        Ok(row.members)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg(joints: u8) -> StreamConfig {
        StreamConfig {
            joints,
            cont: Continuity::C1,
            exp: -16,
            tick_us: 1000,
            span_k: 8,
            atoms: None,
            warps: false,
            laws: false,
            pred: Predictors::default(),
        }
    }

    /// Every warp round-trips through its 4-bit code; a stream without
    /// warps spends no bit on them, one with warps one bit per block with
    /// coefficients plus four for a warp; the decoder builds the warped
    /// segment.
    #[test]
    fn warps_round_trip_and_cost_what_bit_len_says() {
        for k in -MAX_WARP..=MAX_WARP {
            if k != 0 {
                assert_eq!(warp_from_code(warp_code(k)), Some(k));
            }
        }
        let plain = cfg(1);
        let warped = StreamConfig {
            warps: true,
            ..plain
        };
        let mut b = Block {
            n: 4,
            s: 0,
            k: 3,
            kb: 1,
            warp: -8,
            ..Block::default()
        };
        b.z[..4].copy_from_slice(&[9, -4, 2, 1]);
        let unwarped = Block { warp: 0, ..b };
        assert_eq!(b.bit_len(&warped), unwarped.bit_len(&plain) + 5);
        assert_eq!(unwarped.bit_len(&warped), unwarped.bit_len(&plain) + 1);
        for blk in [b, unwarped, Block { warp: 8, ..b }, Block { warp: 3, ..b }] {
            let mut buf = [0u8; 32];
            let mut w = BitWriter::new(&mut buf);
            blk.write(&warped, false, &mut w).unwrap();
            let bits = w.position();
            assert_eq!(bits as u32, blk.bit_len(&warped));
            let mut rd = BitReader::with_bits(&buf, bits);
            assert_eq!(Block::read(&warped, false, &mut rd).unwrap(), blk);
            let seg = block_segment(&warped, &blk, None, None, (0.0, 1.0), State::default());
            assert_eq!(seg.warp, f64::from(blk.warp) / 8.0);
        }
        // In a stream without warps a block's warp is not coded (and not applied).
        let seg = block_segment(&plain, &b, None, None, (0.0, 1.0), State::default());
        assert_eq!(seg.warp, 0.0);
    }

    /// A row with a time law round-trips, costs what `bit_len` says (its
    /// blocks spend no warp bit), and the decoder builds segments on the
    /// law; a law out of range, or in a C2 stream, is a typed error.
    #[test]
    fn law_rows_round_trip_and_bad_laws_are_refused() {
        let c = StreamConfig {
            warps: true,
            laws: true,
            ..cfg(2)
        };
        let law = Law {
            ta: 900,
            te: 1000,
            s0: 40,
            s1: 7,
        };
        let mut row = Row {
            members: 0b11,
            law: Some(law),
            ..Row::default()
        };
        row.ticks[..2].copy_from_slice(&[300, 300]);
        row.blocks[0] = Block {
            n: 4,
            s: 1,
            k: 3,
            kb: 2,
            ..Block::default()
        };
        row.blocks[0].z[..4].copy_from_slice(&[9, -4, 2, 1]);
        let b = row.blocks[0];
        assert_eq!(b.bit_len_in(&c, true) + 1, b.bit_len(&c));
        assert_eq!(
            row.bit_len(&c),
            law_len(Some(&law)) + span_len(&c, 300, None) + 1 + b.bit_len_in(&c, true) + 1
        );
        let mut buf = [0u8; 64];
        let mut w = BitWriter::new(&mut buf);
        row.write(&c, &mut w).unwrap();
        let bits = w.position();
        assert_eq!(bits as u32, row.bit_len(&c));
        let mut rd = BitReader::with_bits(&buf, bits);
        assert_eq!(Row::read(&c, 0b11, &mut rd).unwrap(), row);
        let mut dec = StreamDecoder::new(0.0);
        dec.start(&StartRecord {
            config: c,
            p0: [0; MAX_JOINTS],
        });
        let mut segs = [Segment::hold(0.0, 1.0, State::default(), c.cont); MAX_JOINTS];
        dec.row(&row, &mut segs).unwrap();
        assert_eq!(segs[0].law, Some(law));
        assert_eq!(segs[1].law, None, "a hold runs on no law");
        // Out of range: ta + te > 4096, a speed above 1024, a law under C2.
        for (ta, te, s0) in [(3000u64, 2000u64, 1u64), (100, 100, 16385)] {
            let mut buf = [0u8; 16];
            let mut w = BitWriter::new(&mut buf);
            w.bit(true).unwrap();
            w.bits(ta, 12).unwrap();
            w.bits(te, 12).unwrap();
            w.eg(s0, LAW_SPEED_K).unwrap();
            w.eg(0, LAW_SPEED_K).unwrap();
            let n = w.position();
            let mut rd = BitReader::with_bits(&buf, n);
            assert_eq!(read_law(&c, &mut rd), Err(StreamError::BadLaw));
        }
        let c2 = StreamConfig {
            cont: Continuity::C2,
            ..c
        };
        let mut buf = [0u8; 32];
        let mut w = BitWriter::new(&mut buf);
        StartRecord {
            config: c2,
            p0: [0; MAX_JOINTS],
        }
        .write(&mut w)
        .unwrap();
        let n = w.position();
        let mut rd = BitReader::with_bits(&buf, n);
        assert_eq!(StartRecord::read(&mut rd), Err(StreamError::BadLaw));
    }

    /// Predictor tables round-trip through the start record and malformed
    /// ones are refused; a predicted block carries its bit only where its
    /// predictors are members with its span, and decodes to its residual
    /// plus the predictors' weighted coefficients on their warp.
    #[test]
    fn predicted_blocks_round_trip_and_add_their_predictors() {
        let mut pred = Predictors::default();
        pred.minus[2] = 0b011;
        assert!(pred.is_valid(3));
        let c = StreamConfig {
            warps: true,
            pred,
            ..cfg(3)
        };
        let st = StartRecord {
            config: c,
            p0: [5, -7, 9, 0, 0, 0, 0, 0],
        };
        let mut buf = [0u8; 64];
        let mut w = BitWriter::new(&mut buf);
        st.write(&mut w).unwrap();
        let n = w.position();
        assert_eq!(n as u32, st.bit_len());
        let mut rd = BitReader::with_bits(&buf, n);
        assert_eq!(StartRecord::read(&mut rd).unwrap(), st);
        // Weight code 3 is reserved; a predicted joint needs a predictor.
        for bad in [
            [true, true, true, true, true],
            [true, true, false, false, false],
        ] {
            let mut buf = [0u8; 4];
            let mut w = BitWriter::new(&mut buf);
            // Three joints: flag, joint 1 has predictors (2 bits), ...
            for &bit in &bad {
                w.bit(bit).unwrap();
            }
            w.bits(0, 8).unwrap();
            let n = w.position();
            let mut rd = BitReader::with_bits(&buf, n);
            assert_eq!(Predictors::read(3, &mut rd), Err(StreamError::BadPredictor));
        }
        let mut row = Row {
            members: 0b111,
            ..Row::default()
        };
        row.ticks[..3].copy_from_slice(&[40, 40, 40]);
        for (j, z) in [(0, [30i64, -2, 5]), (1, [-12, 4, 1])] {
            row.blocks[j] = Block {
                n: 3,
                s: 0,
                k: 3,
                kb: 2,
                warp: 3,
                ..Block::default()
            };
            row.blocks[j].z[..3].copy_from_slice(&z);
        }
        row.blocks[2] = Block {
            n: 2,
            s: 2,
            k: 1,
            pred: true,
            ..Block::default()
        };
        row.blocks[2].z[..2].copy_from_slice(&[1, -1]);
        assert!(row.predictable(&c, 2));
        let mut buf = [0u8; 64];
        let mut w = BitWriter::new(&mut buf);
        row.write(&c, &mut w).unwrap();
        let n = w.position();
        assert_eq!(n as u32, row.bit_len(&c));
        let mut rd = BitReader::with_bits(&buf, n);
        assert_eq!(Row::read(&c, 0b111, &mut rd).unwrap(), row);
        let mut dec = StreamDecoder::new(0.0);
        dec.start(&st);
        let mut segs = [Segment::hold(0.0, 1.0, State::default(), c.cont); MAX_JOINTS];
        dec.row(&row, &mut segs).unwrap();
        let step = |s| c.step(s);
        for i in 0..3 {
            let own = if i < 2 {
                row.blocks[2].z[i] as f64 * step(2)
            } else {
                0.0
            };
            let want = own - segs[0].c[i] - segs[1].c[i];
            assert_eq!(segs[2].c[i], want, "coefficient {i}");
        }
        assert_eq!(segs[2].n, 3);
        assert_eq!(segs[2].warp, 3.0 / 8.0);
        // A predictor with another span: no prediction bit, no prediction.
        row.ticks[1] = 41;
        assert!(!row.predictable(&c, 2));
    }

    /// Three joints with their own spans: rows carry exactly the joints
    /// whose segments end first, and a span equal to the previous member's
    /// costs one bit.
    #[test]
    fn per_joint_spans_round_trip_and_schedule_members() {
        let c = cfg(3);
        let mut sched = Schedule::new(3);
        assert_eq!(sched.members(), 0b111);
        let mut rows = alloc::vec::Vec::new();
        // Row 0: spans 10, 10, 4 → the third costs flag + code.
        let mut r0 = Row {
            members: sched.members(),
            ..Row::default()
        };
        r0.ticks[..3].copy_from_slice(&[10, 10, 4]);
        r0.blocks[1] = Block {
            n: 2,
            s: 1,
            k: 2,
            ..Block::default()
        };
        r0.blocks[1].z[..2].copy_from_slice(&[3, -5]);
        assert_eq!(
            r0.bit_len(&c),
            span_len(&c, 10, None)
                + 1
                + span_len(&c, 4, Some(10))
                + r0.blocks.iter().take(3).map(|b| b.bit_len(&c)).sum::<u32>()
        );
        sched.advance(&r0);
        rows.push(r0);
        // Now only joint 2 ends first (tick 4).
        assert_eq!(sched.start(), 4);
        assert_eq!(sched.members(), 0b100);
        let mut r1 = Row {
            members: sched.members(),
            ..Row::default()
        };
        r1.ticks[2] = 6;
        sched.advance(&r1);
        rows.push(r1);
        assert_eq!(sched.members(), 0b111);
        assert_eq!(sched.horizon(), 10);
        let mut buf = [0u8; 64];
        let mut w = BitWriter::new(&mut buf);
        for r in &rows {
            r.write(&c, &mut w).unwrap();
        }
        let bits = w.position();
        assert_eq!(bits as u32, rows.iter().map(|r| r.bit_len(&c)).sum::<u32>());
        let mut rd = BitReader::with_bits(&buf, bits);
        let mut s2 = Schedule::new(3);
        for r in &rows {
            let got = Row::read(&c, s2.members(), &mut rd).unwrap();
            assert_eq!(&got, r);
            s2.advance(&got);
        }
        assert_eq!(rd.remaining(), 0);
    }

    #[test]
    fn decoder_refuses_a_row_with_other_members() {
        let c = cfg(2);
        let mut dec = StreamDecoder::new(0.0);
        dec.start(&StartRecord {
            config: c,
            p0: [0; MAX_JOINTS],
        });
        let mut segs = [Segment::hold(0.0, 1.0, State::default(), c.cont); MAX_JOINTS];
        let mut r = Row {
            members: 0b11,
            ..Row::default()
        };
        r.ticks[1] = 3;
        assert_eq!(dec.row(&r, &mut segs), Ok(0b11));
        // Joint 0 ends at tick 1, joint 1 at tick 3: only joint 0 is due.
        let wrong = Row::default();
        assert_eq!(
            dec.row(&wrong, &mut segs),
            Err(StreamError::Members {
                expected: 0b01,
                found: 0xFF
            })
        );
        assert_eq!(dec.next_start(), 1e-3);
    }
}
