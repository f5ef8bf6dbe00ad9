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
//! the nominal rate.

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

    /// Time on the bus [s] at `nominal_bps` / `data_bps`.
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

/// Exact length: dynamic stuffing counted over this frame's bit stream
/// (a stuff bit after five equal bits; the stuff bit starts the next run).
pub fn exact_bits(f: &FdFrame) -> FrameBits {
    let mut run_bit = None;
    let mut run = 0u32;
    let mut pos = 0u32; // bits before stuffing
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
            // Stuff bit of opposite polarity, which begins a new run.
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
