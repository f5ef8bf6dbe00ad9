//! Frame length in bits and time on the bus, per ISO 11898-1:2015 (the same
//! accounting as Linux `include/linux/can/length.h`), 11-bit identifier, bit
//! rate switch on, error-active transmitter.
//!
//! | field | bits | phase |
//! |---|---|---|
//! | SOF, ID, RRS, IDE, FDF, res, BRS | 17 | nominal |
//! | ESI, DLC | 5 | data |
//! | data | 8·len | data |
//! | stuff count + parity | 4 | data |
//! | CRC-17 (len ≤ 16) / CRC-21 | 17 / 21 | data |
//! | fixed stuff bits in the CRC field | 6 / 7 | data |
//! | CRC delimiter | 1 | nominal |
//! | ACK slot, ACK delimiter, EOF | 9 | nominal |
//! | intermission | 3 | nominal |
//!
//! Dynamic stuff bits (SOF to the end of the data field) are counted exactly
//! over the frame's own bit stream by [`exact_bits`]; [`worst_bits`] adds
//! `(n − 1)/4` for `n` bits. Stuff bits within the first 17 bits travel at
//! the nominal rate. [`fd_frame_bits`] produces the frame's whole bit
//! sequence as transmitted, with the real CRC-17 / CRC-21 and the stuff
//! count, and tests check that its bits equal [`exact_bits`]: the CRC field
//! is stuffed with fixed stuff bits, so its length does not depend on the
//! CRC's value.

use crate::frame::FdFrame;

/// A frame's length split by bit rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FrameBits {
    /// Bits at the nominal (arbitration) rate.
    pub nominal: u32,
    /// Bits at the data rate.
    pub data: u32,
}

impl FrameBits {
    /// All bits.
    pub fn total(&self) -> u32 {
        self.nominal + self.data
    }

    /// Time on the bus \[s\] at `nominal_bps` / `data_bps`.
    pub fn seconds(&self, nominal_bps: f64, data_bps: f64) -> f64 {
        f64::from(self.nominal) / nominal_bps + f64::from(self.data) / data_bps
    }
}

const TAIL_NOMINAL: u32 = 1 + 9 + 3;

fn crc_field(len: usize) -> u32 {
    // stuff count 4 + CRC + fixed stuff bits
    if len <= 16 {
        4 + 17 + 6
    } else {
        4 + 21 + 7
    }
}

/// Length with worst-case dynamic stuffing, for a payload of `len` bytes.
pub fn worst_bits(len: usize) -> FrameBits {
    let n = 22 + 8 * len as u32;
    let stuffed = n + (n - 1) / 4;
    let nominal = 17 + (17 - 1) / 4 + TAIL_NOMINAL;
    FrameBits {
        nominal,
        data: stuffed - (17 + (17 - 1) / 4) + crc_field(len),
    }
}

/// Length with no dynamic stuff bits at all (the best case), for `len` bytes.
pub fn best_bits(len: usize) -> FrameBits {
    FrameBits {
        nominal: 17 + TAIL_NOMINAL,
        data: 5 + 8 * len as u32 + crc_field(len),
    }
}

/// The bits SOF … end of data as transmitted (before stuffing), MSB first:
/// SOF 0, ID, RRS 0, IDE 0, FDF 1, res 0, BRS 1, ESI 0, DLC, data.
#[cfg(test)]
fn for_each_header_bit(f: &FdFrame, mut put: impl FnMut(bool)) {
    put(false);
    for i in (0..11).rev() {
        put((f.id() >> i) & 1 == 1);
    }
    for b in [false, false, true, false, true, false] {
        put(b);
    }
    let dlc = f.dlc();
    for i in (0..4).rev() {
        put((dlc >> i) & 1 == 1);
    }
    for &byte in f.data() {
        for i in (0..8).rev() {
            put((byte >> i) & 1 == 1);
        }
    }
}

/// Stuffing state after a bit: the last bit's value and how many equal bits
/// end the stream (1 ..= 4; a run of five is cut by a stuff bit).
#[derive(Clone, Copy)]
struct Run {
    bit: bool,
    len: u8,
}

impl Run {
    /// Feeds one bit; returns whether a stuff bit follows it.
    #[inline]
    fn push(&mut self, b: bool) -> bool {
        if b == self.bit {
            self.len += 1;
        } else {
            self.bit = b;
            self.len = 1;
        }
        if self.len == 5 {
            // The stuff bit has the opposite polarity and begins a new run.
            self.bit = !b;
            self.len = 1;
            true
        } else {
            false
        }
    }

    const fn index(self) -> usize {
        (self.bit as usize) << 2 | (self.len as usize - 1)
    }
}

/// The stuffing table for bytes, indexed by `state << 8 | byte` for the
/// state before `byte` (bit << 2 | run − 1) sent MSB first. An entry holds
/// the state after it, already shifted left by 8, and in its low byte the
/// stuff bits inserted while sending it: the next index is the entry's high
/// part plus the next byte (one load, a mask and an or per byte on the
/// dependency chain). Built at compile time from the bit rule.
const STUFF8: [u16; 8 << 8] = stuff_table::<{ 8 << 8 }>(8);
/// The same for 5-bit chunks (ESI and the DLC), indexed by
/// `state << 5 | chunk`; the entry's state is shifted left by 8 as in
/// [`STUFF8`].
const STUFF5: [u16; 8 << 5] = stuff_table::<{ 8 << 5 }>(5);

/// Next state (shifted left by 8) and stuff count of every `width`-bit
/// chunk from every state: `N` = 8 << `width` entries.
const fn stuff_table<const N: usize>(width: usize) -> [u16; N] {
    let mut table = [0u16; N];
    let mut s = 0;
    while s < 8 {
        let mut chunk = 0;
        while chunk < 1 << width {
            let mut bit = s >> 2 == 1;
            let mut len = (s & 3) + 1;
            let mut stuffed = 0;
            let mut i = width;
            while i > 0 {
                i -= 1;
                let b = (chunk >> i) & 1 == 1;
                if b == bit {
                    len += 1;
                } else {
                    bit = b;
                    len = 1;
                }
                if len == 5 {
                    bit = !b;
                    len = 1;
                    stuffed += 1;
                }
            }
            table[s << width | chunk] = ((((bit as usize) << 2 | (len - 1)) << 8) | stuffed) as u16;
            chunk += 1;
        }
        s += 1;
    }
    table
}

/// Sends `bytes` from stuffing state `at` (the state shifted left by 8):
/// the stuff bits inserted and the state after (shifted).
#[inline]
fn stuff_bytes(mut at: usize, bytes: &[u8]) -> (u32, usize) {
    let mut stuffed = 0u32;
    for &byte in bytes {
        // The mask is a no-op (at ≤ 0x700) that spares the bounds check.
        let e = STUFF8[(at | usize::from(byte)) & 0x7FF];
        stuffed += u32::from(e & 0xFF);
        at = usize::from(e & 0x700);
    }
    (stuffed, at)
}

/// Exact length: dynamic stuffing counted over this frame's bit stream
/// (a stuff bit after five equal bits; the stuff bit starts the next run).
/// A chunk at a time through tables: the 16 arbitration-phase bits after
/// SOF (identifier, RRS, IDE, FDF, res, BRS: every stuff bit there is at
/// the nominal rate) as two bytes, then ESI and the DLC as one 5-bit chunk,
/// then the payload; `tests` check it against the bit rule.
pub fn exact_bits(f: &FdFrame) -> FrameBits {
    // SOF (dominant) starts a run of one after the recessive idle bus.
    let id = f.id();
    let (stuff_nominal, at) = stuff_bytes(
        Run { bit: false, len: 1 }.index() << 8,
        &[(id >> 3) as u8, ((id & 7) as u8) << 5 | 0b0_0101],
    );
    // ESI (dominant), then the DLC, in the data phase: one 5-bit chunk.
    let e = STUFF5[(at >> 3 | usize::from(f.dlc() & 0xF)) & 0xFF];
    let (stuff_payload, _) = stuff_bytes(usize::from(e & 0x700), f.data());
    let len = f.data().len();
    FrameBits {
        nominal: 17 + stuff_nominal + TAIL_NOMINAL,
        data: 5 + 8 * len as u32 + u32::from(e & 0xFF) + stuff_payload + crc_field(len),
    }
}

fn for_each_header_bit_no_data(f: &FdFrame, mut put: impl FnMut(bool)) {
    put(false);
    for i in (0..11).rev() {
        put((f.id() >> i) & 1 == 1);
    }
    for b in [false, false, true, false, true, false] {
        put(b);
    }
    let dlc = f.dlc();
    for i in (0..4).rev() {
        put((dlc >> i) & 1 == 1);
    }
}

/// CRC-17 polynomial of CAN FD (payloads up to 16 bytes), without the x¹⁷ term.
pub const CRC17_POLY: u32 = 0x1_685B;
/// CRC-21 polynomial of CAN FD (payloads above 16 bytes), without the x²¹ term.
pub const CRC21_POLY: u32 = 0x10_2899;

/// Non-reflected CRC of `width` bits over a bit sequence, MSB first, from
/// register `init`, no final XOR. With `init = 0` and the bits of the ASCII
/// bytes `123456789` this gives the catalogue check values of CRC-17/CAN-FD
/// (0x04F03) and CRC-21/CAN-FD (0x0ED841); CAN FD frames start the register
/// at `1 << (width − 1)` (ISO 11898-1:2015).
pub fn crc_bits(bits: impl IntoIterator<Item = bool>, width: u32, poly: u32, init: u32) -> u32 {
    let mask = (1u32 << width) - 1;
    let mut reg = init & mask;
    for b in bits {
        let top = (reg >> (width - 1)) & 1 == 1;
        reg = (reg << 1) & mask;
        if top ^ b {
            reg ^= poly;
        }
    }
    reg
}

/// Which part of a CAN-FD frame a transmitted bit belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BitKind {
    /// A frame bit (SOF … CRC, delimiters, ACK, EOF, intermission).
    Frame,
    /// A dynamic stuff bit (after five equal bits, SOF … data).
    Stuff,
    /// A fixed stuff bit of the CRC field.
    FixedStuff,
}

/// The frame's whole bit sequence as the transmitter drives it, from SOF to
/// the end of intermission (ACK slot recessive, as sent): `put(bit,
/// data_phase, kind)` for each bit. Dynamic stuffing from SOF to the end of
/// the data field; the stuff count (dynamic stuff bits mod 8, Gray-coded,
/// then even parity); the CRC-17 or CRC-21 over SOF … stuff count including
/// the dynamic stuff bits, register started at `1 << (width − 1)`; fixed
/// stuff bits (the complement of the bit before) ahead of the stuff count
/// and after every fourth bit of the CRC field. Returns the CRC. The bits
/// counted here equal [`exact_bits`], split the same way between the
/// phases; a test checks both on random frames, and that no six equal bits
/// occur from SOF to the end of the CRC sequence.
pub fn fd_frame_bits(f: &FdFrame, mut put: impl FnMut(bool, bool, BitKind)) -> u32 {
    let len = f.data().len();
    let (width, poly) = if len <= 16 {
        (17, CRC17_POLY)
    } else {
        (21, CRC21_POLY)
    };
    let mask = (1u32 << width) - 1;
    let mut reg = 1u32 << (width - 1);
    let crc_push = |reg: &mut u32, b: bool| {
        let top = (*reg >> (width - 1)) & 1 == 1;
        *reg = (*reg << 1) & mask;
        if top ^ b {
            *reg ^= poly;
        }
    };
    let mut run = Run { bit: true, len: 0 };
    let mut pos = 0u32;
    let mut stuffed = 0u32;
    let mut last = true;
    let mut header = [false; 22 + 8 * 64];
    let mut n = 0usize;
    for_each_header_bit_no_data(f, |b| {
        header[n] = b;
        n += 1;
    });
    for &byte in f.data() {
        for i in (0..8).rev() {
            header[n] = (byte >> i) & 1 == 1;
            n += 1;
        }
    }
    for &b in &header[..n] {
        pos += 1;
        let data = pos > 17;
        put(b, data, BitKind::Frame);
        crc_push(&mut reg, b);
        last = b;
        if run.push(b) {
            let s = !b;
            put(s, data, BitKind::Stuff);
            crc_push(&mut reg, s);
            stuffed += 1;
            last = s;
        }
    }
    // Stuff count: Gray code of (count mod 8), then even parity.
    let c = (stuffed % 8) as u8;
    let g = c ^ (c >> 1);
    let sc = [g & 4 != 0, g & 2 != 0, g & 1 != 0, g.count_ones() % 2 == 1];
    for &b in &sc {
        crc_push(&mut reg, b);
    }
    let crc = reg;
    // CRC field: stuff count then CRC, a fixed stuff bit first and after every fourth bit.
    let mut field = [false; 4 + 21];
    field[..4].copy_from_slice(&sc);
    for i in 0..width as usize {
        field[4 + i] = (crc >> (width as usize - 1 - i)) & 1 == 1;
    }
    for (i, &b) in field[..4 + width as usize].iter().enumerate() {
        if i % 4 == 0 {
            put(!last, true, BitKind::FixedStuff);
        }
        put(b, true, BitKind::Frame);
        last = b;
    }
    // CRC delimiter, ACK slot (recessive as sent), ACK delimiter, EOF, intermission.
    for _ in 0..TAIL_NOMINAL {
        put(true, false, BitKind::Frame);
    }
    crc
}

/// Classical CAN (ISO 11898-1 CAN 2.0A) frame length in bits, for a payload
/// of at most 8 bytes, with the bit stream stuffed exactly: SOF, 11-bit ID,
/// RTR, IDE, r0, DLC, data and the real CRC-15 are stuffed; CRC delimiter,
/// ACK slot and delimiter, EOF and intermission (13 bits) are not. All bits
/// travel at the one bit rate (reported as `nominal`). `None` above 8 bytes.
pub fn classic_exact_bits(id: u16, data: &[u8]) -> Option<u32> {
    if data.len() > 8 || id > 0x7FF {
        return None;
    }
    let mut crc = Crc15::default();
    let mut run = Run { bit: true, len: 0 };
    let mut n = 0u32;
    let mut stuff = 0u32;
    let mut put = |b: bool, crc: &mut Crc15| {
        crc.push(b);
        n += 1;
        stuff += u32::from(run.push(b));
    };
    put(false, &mut crc);
    for i in (0..11).rev() {
        put((id >> i) & 1 == 1, &mut crc);
    }
    for b in [false, false, false] {
        put(b, &mut crc);
    }
    let dlc = data.len() as u8;
    for i in (0..4).rev() {
        put((dlc >> i) & 1 == 1, &mut crc);
    }
    for &byte in data {
        for i in (0..8).rev() {
            put((byte >> i) & 1 == 1, &mut crc);
        }
    }
    let c = crc.0;
    let mut dummy = Crc15::default();
    for i in (0..15).rev() {
        put((c >> i) & 1 == 1, &mut dummy);
    }
    Some(n + stuff + 13)
}

/// Classical CAN frame length with worst-case stuffing (135 bits for 8 bytes).
pub fn classic_worst_bits(len: usize) -> u32 {
    let n = 19 + 8 * len.min(8) as u32 + 15;
    n + (n - 1) / 4 + 13
}

/// CRC-15/CAN (polynomial 0x4599, initial value 0) over unstuffed bits.
#[derive(Default)]
struct Crc15(u16);

impl Crc15 {
    fn push(&mut self, b: bool) {
        let top = (self.0 >> 14) & 1 == 1;
        self.0 = (self.0 << 1) & 0x7FFF;
        if top != b {
            self.0 ^= 0x4599;
        }
    }
}

/// CRC-15/CAN of a classical frame's SOF … data bits (exposed for tests and
/// for tools that check logs against controllers).
pub fn classic_crc15(id: u16, data: &[u8]) -> u16 {
    let mut crc = Crc15::default();
    crc.push(false);
    for i in (0..11).rev() {
        crc.push((id >> i) & 1 == 1);
    }
    for _ in 0..3 {
        crc.push(false);
    }
    let dlc = data.len().min(8) as u8;
    for i in (0..4).rev() {
        crc.push((dlc >> i) & 1 == 1);
    }
    for &byte in data.iter().take(8) {
        for i in (0..8).rev() {
            crc.push((byte >> i) & 1 == 1);
        }
    }
    crc.0
}

/// The physical layer: bit rates and frame format.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Phy {
    /// CAN FD with bit-rate switching: arbitration at `nominal_bps`, the data
    /// phase (ESI … CRC) at `data_bps`.
    Fd {
        /// Nominal (arbitration) bit rate [bit/s].
        nominal_bps: u32,
        /// Data-phase bit rate [bit/s].
        data_bps: u32,
    },
    /// Classical CAN (payloads of at most 8 bytes) at one bit rate.
    Classic {
        /// Bit rate [bit/s].
        bps: u32,
    },
}

impl Default for Phy {
    /// CAN FD at 1 Mbit/s nominal, 5 Mbit/s data.
    fn default() -> Self {
        Phy::FD_1_5
    }
}

impl Phy {
    /// CAN FD 1 / 5 Mbit/s (the default).
    pub const FD_1_5: Phy = Phy::Fd {
        nominal_bps: 1_000_000,
        data_bps: 5_000_000,
    };
    /// CAN FD 1 / 2 Mbit/s.
    pub const FD_1_2: Phy = Phy::Fd {
        nominal_bps: 1_000_000,
        data_bps: 2_000_000,
    };
    /// CAN FD 1 / 8 Mbit/s.
    pub const FD_1_8: Phy = Phy::Fd {
        nominal_bps: 1_000_000,
        data_bps: 8_000_000,
    };
    /// Classical CAN at 1 Mbit/s.
    pub const CLASSIC_1M: Phy = Phy::Classic { bps: 1_000_000 };

    /// The nominal (arbitration) bit rate [bit/s].
    pub fn nominal_bps(&self) -> u32 {
        match *self {
            Phy::Fd { nominal_bps, .. } => nominal_bps,
            Phy::Classic { bps } => bps,
        }
    }

    /// Largest payload this physical layer carries \[bytes\].
    pub fn max_payload(&self) -> usize {
        match self {
            Phy::Fd { .. } => 64,
            Phy::Classic { .. } => 8,
        }
    }

    /// Duration of `bits` nominal-rate bits \[ns\], rounded up.
    pub fn nominal_ns(&self, bits: u64) -> u64 {
        (bits * 1_000_000_000).div_ceil(u64::from(self.nominal_bps()))
    }

    /// Bits of `f` on the wire (exact stuffing), `None` if it does not fit.
    pub fn frame_bits(&self, f: &FdFrame) -> Option<u32> {
        match self {
            Phy::Fd { .. } => Some(exact_bits(f).total()),
            Phy::Classic { .. } => classic_exact_bits(f.id(), f.data()),
        }
    }

    /// [`Self::frame_bits`] and [`Self::frame_ns`] from one count of the
    /// frame's stuff bits.
    pub fn frame_bits_ns(&self, f: &FdFrame) -> Option<(u32, u64)> {
        match *self {
            Phy::Fd {
                nominal_bps,
                data_bps,
            } => {
                let b = exact_bits(f);
                // In u64 whenever it fits (every real bit rate): a u128
                // division is a library call.
                let (n, d) = (u64::from(nominal_bps), u64::from(data_bps));
                let narrow = u64::from(b.nominal)
                    .checked_mul(d)
                    .zip(u64::from(b.data).checked_mul(n))
                    .and_then(|(x, y)| x.checked_add(y))
                    .and_then(|s| s.checked_mul(1_000_000_000))
                    .zip(n.checked_mul(d))
                    .map(|(num, den)| num.div_ceil(den));
                let ns = narrow.unwrap_or_else(|| {
                    let (n, d) = (u128::from(n), u128::from(d));
                    let num = (u128::from(b.nominal) * d + u128::from(b.data) * n) * 1_000_000_000;
                    num.div_ceil(n * d) as u64
                });
                Some((b.total(), ns))
            }
            Phy::Classic { .. } => Some((self.frame_bits(f)?, self.frame_ns(f)?)),
        }
    }

    /// Time on the bus of `f` \[ns\] (SOF to the end of intermission), from
    /// the exact bit length with stuffing over its actual bits; `None` if
    /// the payload does not fit this layer.
    pub fn frame_ns(&self, f: &FdFrame) -> Option<u64> {
        match *self {
            Phy::Fd { .. } => self.frame_bits_ns(f).map(|(_, ns)| ns),
            Phy::Classic { bps } => {
                let bits = classic_exact_bits(f.id(), f.data())?;
                Some((u64::from(bits) * 1_000_000_000).div_ceil(u64::from(bps)))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    extern crate std;
    use std::vec::Vec;

    fn ascii_bits(s: &[u8]) -> impl Iterator<Item = bool> + '_ {
        s.iter()
            .flat_map(|&b| (0..8).rev().map(move |i| (b >> i) & 1 == 1))
    }

    #[test]
    fn crc17_and_crc21_match_the_catalogue() {
        assert_eq!(
            crc_bits(ascii_bits(b"123456789"), 17, CRC17_POLY, 0),
            0x04F03
        );
        assert_eq!(
            crc_bits(ascii_bits(b"123456789"), 21, CRC21_POLY, 0),
            0x0E_D841
        );
    }

    #[test]
    fn fd_bit_stream_counts_match_exact_bits_and_obey_stuffing() {
        let mut seed = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        for case in 0..3000 {
            let lens = [0usize, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];
            let len = lens[case % lens.len()];
            let mut d = [0u8; 64];
            for b in d.iter_mut().take(len) {
                // Runs of equal bytes too, which stuff the most.
                *b = match next() % 4 {
                    0 => 0x00,
                    1 => 0xFF,
                    _ => next() as u8,
                };
            }
            let f = FdFrame::new((next() % 0x800) as u16, &d[..len]).unwrap();
            let (mut nominal, mut data) = (0u32, 0u32);
            let mut stream = Vec::new();
            let mut kinds = Vec::new();
            let crc = fd_frame_bits(&f, |b, dp, k| {
                if dp {
                    data += 1;
                } else {
                    nominal += 1;
                }
                stream.push(b);
                kinds.push(k);
            });
            let e = exact_bits(&f);
            assert_eq!((nominal, data), (e.nominal, e.data), "case {case}");
            // No six equal bits from SOF to the end of the CRC sequence.
            let crc_end = stream.len() - TAIL_NOMINAL as usize;
            for w in stream[..crc_end].windows(6) {
                assert!(!w.iter().all(|&b| b == w[0]), "case {case}");
            }
            // A receiver's check: drop stuff bits, recompute over SOF … stuff
            // count, and the CRC it reads must agree; the register fed with
            // the CRC as well ends at 0.
            let width = if len <= 16 { 17 } else { 21 };
            let poly = if width == 17 { CRC17_POLY } else { CRC21_POLY };
            let plain: Vec<bool> = stream[..crc_end]
                .iter()
                .zip(&kinds)
                .filter(|(_, k)| **k != BitKind::FixedStuff)
                .map(|(b, _)| *b)
                .collect();
            let covered = plain.len() - width;
            let got = plain[covered..]
                .iter()
                .fold(0u32, |a, &b| a << 1 | u32::from(b));
            assert_eq!(got, crc);
            assert_eq!(
                crc_bits(
                    plain[..covered].iter().copied(),
                    width as u32,
                    poly,
                    1 << (width - 1)
                ),
                crc
            );
            assert_eq!(
                crc_bits(plain.iter().copied(), width as u32, poly, 1 << (width - 1)),
                0
            );
        }
    }

    /// The bit-by-bit rule over the whole stream, the reference for the table.
    fn exact_bits_bitwise(f: &FdFrame) -> FrameBits {
        let mut run_bit = None;
        let mut run = 0u32;
        let mut pos = 0u32;
        let (mut stuff_nominal, mut stuff_data) = (0u32, 0u32);
        for_each_header_bit(f, |b| {
            pos += 1;
            if Some(b) == run_bit {
                run += 1;
            } else {
                run_bit = Some(b);
                run = 1;
            }
            if run == 5 {
                if pos <= 17 {
                    stuff_nominal += 1;
                } else {
                    stuff_data += 1;
                }
                run_bit = Some(!b);
                run = 1;
            }
        });
        let len = f.data().len();
        FrameBits {
            nominal: 17 + stuff_nominal + TAIL_NOMINAL,
            data: 5 + 8 * len as u32 + stuff_data + crc_field(len),
        }
    }

    #[test]
    fn table_stuffing_equals_the_bit_rule() {
        // A deterministic sweep: every id pattern class and many payloads.
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        for k in 0..20_000u32 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let len = usize::from(crate::frame::DLC_LEN[(x % 16) as usize]);
            let mut d = [0u8; 64];
            for (i, b) in d.iter_mut().enumerate().take(len) {
                // Mix random bytes with runs of 0x00/0xFF to exercise stuffing.
                *b = match (x >> (i % 60)) & 3 {
                    0 => 0,
                    1 => 0xFF,
                    _ => (x >> ((i * 7) % 56)) as u8,
                };
            }
            let id = (k as u16 ^ (x >> 40) as u16) & 0x7FF;
            let f = FdFrame::new(id, &d[..len]).unwrap();
            assert_eq!(exact_bits(&f), exact_bits_bitwise(&f), "{f:?}");
        }
    }

    #[test]
    fn classic_lengths() {
        // Worst case 8 B: 135 bits (the CAN-FD reference's classical figure).
        assert_eq!(classic_worst_bits(8), 135);
        for len in 0..=8 {
            let f = classic_exact_bits(0x123, &[0u8; 8][..len]).unwrap();
            assert!(f <= classic_worst_bits(len) && f >= 19 + 8 * len as u32 + 15 + 13);
        }
        assert_eq!(classic_exact_bits(0x123, &[0; 9]), None);
        // The CRC catalogue's check value of CRC-15/CAN: "123456789" → 0x059E.
        let mut c = Crc15::default();
        for &byte in b"123456789" {
            for i in (0..8).rev() {
                c.push((byte >> i) & 1 == 1);
            }
        }
        assert_eq!(c.0, 0x059E);
        assert_ne!(classic_crc15(0x123, &[1]), classic_crc15(0x123, &[0]));
    }
}
