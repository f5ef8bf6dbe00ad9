//! Bit-level I/O for the segment stream: MSB-first bit packing and
//! exp-Golomb codes.
//!
//! [`BitReader`] borrows a byte slice and never panics: reading past the end
//! returns [`BitError::UnexpectedEnd`]. [`BitWriter`] writes into a
//! caller-owned byte buffer and reports [`BitError::BufferFull`].

/// Bit-stream errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum BitError {
    /// The stream ended inside a field.
    #[error("bit stream ended inside a field")]
    UnexpectedEnd,
    /// The writer's buffer is full.
    #[error("bit buffer full")]
    BufferFull,
    /// An exp-Golomb code longer than 64 bits (corrupt input).
    #[error("exp-Golomb code too long")]
    CodeTooLong,
}

/// Reads bits MSB-first from a byte slice.
#[derive(Debug, Clone)]
pub struct BitReader<'a> {
    buf: &'a [u8],
    pos: usize,
    end: usize,
}

impl<'a> BitReader<'a> {
    /// A reader over all bits of `buf`.
    pub fn new(buf: &'a [u8]) -> Self {
        Self {
            buf,
            pos: 0,
            end: buf.len() * 8,
        }
    }

    /// A reader over the first `bits` bits of `buf` (all of it if `bits`
    /// exceeds it).
    pub fn with_bits(buf: &'a [u8], bits: usize) -> Self {
        Self {
            buf,
            pos: 0,
            end: bits.min(buf.len() * 8),
        }
    }

    /// A reader over the first `bits` bits of `buf` whose next bit is bit
    /// `pos` (clamped to the end).
    pub fn starting_at(buf: &'a [u8], bits: usize, pos: usize) -> Self {
        let mut r = Self::with_bits(buf, bits);
        r.pos = pos.min(r.end);
        r
    }

    /// Bits read so far.
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Bits left.
    pub fn remaining(&self) -> usize {
        self.end - self.pos
    }

    /// One bit.
    #[inline]
    pub fn bit(&mut self) -> Result<bool, BitError> {
        if self.pos >= self.end {
            return Err(BitError::UnexpectedEnd);
        }
        let b = (self.buf[self.pos / 8] >> (7 - self.pos % 8)) & 1;
        self.pos += 1;
        Ok(b == 1)
    }

    /// `n ≤ 64` bits as an unsigned integer, MSB first.
    #[inline]
    pub fn bits(&mut self, n: u32) -> Result<u64, BitError> {
        if self.remaining() < n as usize {
            return Err(BitError::UnexpectedEnd);
        }
        if n == 0 {
            return Ok(0);
        }
        if n <= 32 {
            // One window (every field of a stream but a few long codes).
            let v = self.peek32() >> (32 - n);
            self.pos += n as usize;
            return Ok(u64::from(v));
        }
        // A byte at a time: at most 9 steps whatever `n` (a joint on a
        // Cortex-M reads every frame with this).
        let mut v = 0u64;
        let mut left = n;
        while left > 0 {
            let off = (self.pos % 8) as u32;
            let take = (8 - off).min(left);
            let byte = u32::from(self.buf[self.pos / 8]);
            let chunk = (byte >> (8 - off - take)) & ((1u32 << take) - 1);
            v = (v << take) | u64::from(chunk);
            self.pos += take as usize;
            left -= take;
        }
        Ok(v)
    }

    /// The next 32 bits, MSB first, with zeros for bits past the end.
    #[inline]
    fn peek32(&self) -> u32 {
        // Four bytes and the top of a fifth, in 32-bit arithmetic (a
        // Cortex-M has no 64-bit shifts).
        Self::window_at(self.buf, self.pos, self.end - self.pos)
    }

    /// Unsigned exp-Golomb code of order `k`.
    #[inline]
    pub fn eg(&mut self, k: u32) -> Result<u64, BitError> {
        // A code of at most 32 bits (most of a stream's) from one window:
        // its leading zeros, then `zeros + k + 1` bits that start with the
        // one.
        if let Some((v, len)) = self.short_eg(k) {
            self.pos += len as usize;
            return Ok(u64::from(v >> (32 - len)) - (1u64 << k));
        }
        self.eg_slow(k)
    }

    /// The next 32-bit window and the length of the exp-Golomb code of
    /// order `k` it begins with, if that code is at most 32 bits long and
    /// fits what is left.
    #[inline]
    fn short_eg(&self, k: u32) -> Option<(u32, u32)> {
        let v = self.peek32();
        let len = 2 * v.leading_zeros() + k + 1;
        (v != 0 && len <= 32 && len as usize <= self.end - self.pos).then_some((v, len))
    }

    /// Skips an exp-Golomb code of order `k` if it is at most 32 bits long
    /// and fits what is left (then its value is below 2³²): true; else
    /// reads nothing and returns false (read it with [`Self::eg`]). A
    /// reader that only checks a code's syntax takes this first.
    #[inline]
    pub fn skip_short_eg(&mut self, k: u32) -> bool {
        let short = self.short_eg(k);
        if let Some((_, len)) = short {
            self.pos += len as usize;
        }
        short.is_some()
    }

    /// Skips up to `n` exp-Golomb codes of order `k` in a row, each as
    /// [`Self::skip_short_eg`] would, and returns how many it skipped: `n`,
    /// or fewer where the next code is longer than 32 bits or does not fit
    /// what is left (then nothing of that code is read; read it with
    /// [`Self::eg`]). The position stays in a register over the run and a
    /// window read once serves as many codes as it holds whole: a drive
    /// checks every coefficient of every joint in each frame it receives.
    #[inline]
    pub fn skip_eg_run(&mut self, k: u32, n: usize) -> usize {
        let mut pos = self.pos;
        let mut i = 0;
        // `v`: the next `have` bits from `pos` at its top, zeros below.
        let (mut v, mut have) = (0u32, 0u32);
        while i < n {
            let avail = self.end - pos;
            // The code's length if its leading one is in the window: read
            // a fresh window when the held bits cannot prove it.
            let mut len = 2 * v.leading_zeros() + k + 1;
            if v == 0 || len > have {
                v = Self::window_at(self.buf, pos, avail);
                have = avail.min(32) as u32;
                len = 2 * v.leading_zeros() + k + 1;
                if v == 0 || len > have {
                    break;
                }
            }
            pos += len as usize;
            // `len` ≤ `have` ≤ 32: a shift by 32 empties the window.
            v = v.checked_shl(len).unwrap_or(0);
            have -= len;
            i += 1;
        }
        self.pos = pos;
        i
    }

    /// The 32 bits of `buf` from bit `pos`, MSB first, zeros past the
    /// `avail` bits left.
    #[inline]
    fn window_at(buf: &[u8], pos: usize, avail: usize) -> u32 {
        let at = pos / 8;
        let off = (pos % 8) as u32;
        let (hi, e) = match buf.get(at..at + 5) {
            Some(&[a, b, c, d, e]) => (u32::from_be_bytes([a, b, c, d]), e),
            _ => {
                let byte = |i: usize| buf.get(at + i).copied().unwrap_or(0);
                (
                    u32::from_be_bytes([byte(0), byte(1), byte(2), byte(3)]),
                    byte(4),
                )
            }
        };
        let v = hi << off | u32::from(e) >> (8 - off);
        if avail >= 32 {
            v
        } else {
            v & !(u32::MAX.checked_shr(avail as u32).unwrap_or(0))
        }
    }

    fn eg_slow(&mut self, k: u32) -> Result<u64, BitError> {
        // The zeros before the first one, a byte at a time: the same result
        // and the same error as reading bit by bit (a zero that makes the
        // prefix reach 63 − k bits is `CodeTooLong`, running out first is
        // `UnexpectedEnd`).
        let mut zeros = 0u32;
        loop {
            if self.pos >= self.end {
                return Err(BitError::UnexpectedEnd);
            }
            let off = (self.pos % 8) as u32;
            let avail = (8 - off).min((self.end - self.pos) as u32);
            // This byte's unread bits at the top of a u8, the rest zero.
            let top = (u32::from(self.buf[self.pos / 8]) << off) & !(0xffu32 >> avail) & 0xff;
            let lz = (top as u8).leading_zeros().min(avail);
            if lz > 0 && zeros + lz + k >= 63 {
                return Err(BitError::CodeTooLong);
            }
            zeros += lz;
            if lz < avail {
                self.pos += lz as usize + 1;
                break;
            }
            self.pos += avail as usize;
        }
        let rest = self.bits(zeros + k)?;
        Ok(((1u64 << (zeros + k)) | rest) - (1u64 << k))
    }

    /// The number of one-bits before the next zero-bit, at most `max`,
    /// consuming them and the zero (if fewer than `max` ones): a unary
    /// code as [`BitSink::ones`] writes it.
    pub fn unary(&mut self, max: u32) -> Result<u32, BitError> {
        if max < 32 {
            // One window: the ones are its leading ones.
            let avail = self.remaining();
            let ones = (!self.peek32()).leading_zeros();
            if ones < max && (ones as usize) < avail {
                self.pos += ones as usize + 1;
                return Ok(ones);
            }
            if ones >= max && max as usize <= avail {
                self.pos += max as usize;
                return Ok(max);
            }
        }
        let mut n = 0;
        while n < max && self.bit()? {
            n += 1;
        }
        Ok(n)
    }

    /// Signed (zig-zag) exp-Golomb code of order `k`.
    pub fn signed_eg(&mut self, k: u32) -> Result<i64, BitError> {
        Ok(unzigzag(self.eg(k)?))
    }
}

/// Writes bits MSB-first into a caller-owned buffer.
#[derive(Debug)]
pub struct BitWriter<'a> {
    buf: &'a mut [u8],
    pos: usize,
}

impl<'a> BitWriter<'a> {
    /// A writer at the start of `buf`; clears it.
    pub fn new(buf: &'a mut [u8]) -> Self {
        buf.iter_mut().for_each(|b| *b = 0);
        Self { buf, pos: 0 }
    }

    /// Bits written.
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Bytes touched (bits rounded up).
    pub fn bytes(&self) -> usize {
        self.pos.div_ceil(8)
    }

    /// One bit.
    #[inline]
    pub fn bit(&mut self, b: bool) -> Result<(), BitError> {
        if self.pos >= self.buf.len() * 8 {
            return Err(BitError::BufferFull);
        }
        if b {
            self.buf[self.pos / 8] |= 1 << (7 - self.pos % 8);
        }
        self.pos += 1;
        Ok(())
    }

    /// The low `n ≤ 64` bits of `v`, MSB first.
    pub fn bits(&mut self, v: u64, n: u32) -> Result<(), BitError> {
        if self.pos + n as usize > self.buf.len() * 8 {
            // What fits, then the error (as bit by bit).
            for i in (0..n).rev() {
                self.bit((v >> i) & 1 == 1)?;
            }
            return Ok(());
        }
        // A byte at a time.
        let mut left = n;
        while left > 0 {
            let off = (self.pos % 8) as u32;
            let take = (8 - off).min(left);
            let chunk = ((v >> (left - take)) as u32) & ((1u32 << take) - 1);
            self.buf[self.pos / 8] |= (chunk << (8 - off - take)) as u8;
            self.pos += take as usize;
            left -= take;
        }
        Ok(())
    }

    /// The first `bits` bits of `src`, MSB first (a byte copy when this
    /// writer is at a byte boundary).
    pub fn append(&mut self, src: &[u8], bits: usize) -> Result<(), BitError> {
        self.append_range(src, 0, bits)
    }

    /// Bits `start..end` of `src`, MSB first: a byte at a time whatever the
    /// two offsets (a byte copy when both are byte-aligned).
    pub fn append_range(&mut self, src: &[u8], start: usize, end: usize) -> Result<(), BitError> {
        let end = end.min(src.len() * 8);
        let start = start.min(end);
        let bits = end - start;
        if self.pos + bits > self.buf.len() * 8 {
            // What fits, then the error (as bit by bit).
            let mut r = BitReader::starting_at(src, end, start);
            while r.remaining() > 0 {
                self.bit(r.bit()?)?;
            }
            return Ok(());
        }
        let whole = bits / 8;
        let (so, wo) = (start % 8, self.pos % 8);
        if so == 0 && wo == 0 {
            let (at, from) = (self.pos / 8, start / 8);
            self.buf[at..at + whole].copy_from_slice(&src[from..from + whole]);
        } else {
            // Four bytes at a time (a joint shifts every segment frame into
            // place with this), then the bytes left.
            let mut i = 0;
            while i + 4 <= whole {
                // Source bits start + 8i .. start + 8i + 32, from five bytes.
                let b = start / 8 + i;
                let w = u64::from(src.get(b + 4).copied().unwrap_or(0))
                    | u64::from(u32::from_be_bytes([
                        src[b],
                        src[b + 1],
                        src[b + 2],
                        src[b + 3],
                    ])) << 8;
                let v = (w >> (8 - so)) as u32;
                // Into the writer's bytes at pos + 8i, over five when unaligned.
                let at = self.pos / 8 + i;
                let d = &mut self.buf[at..at + 4];
                let cur = u32::from_be_bytes([d[0], d[1], d[2], d[3]]) | v >> wo;
                d.copy_from_slice(&cur.to_be_bytes());
                if wo > 0 {
                    self.buf[at + 4] |= (v << (8 - wo)) as u8;
                }
                i += 4;
            }
            for i in i..whole {
                // Source byte i: bits start + 8i .. start + 8i + 8.
                let b = start / 8 + i;
                let hi = u16::from(src[b]) << 8 | u16::from(src.get(b + 1).copied().unwrap_or(0));
                let byte = (hi << so >> 8) as u8;
                // Into the writer's byte at pos + 8i, split over two.
                let at = (self.pos + 8 * i) / 8;
                self.buf[at] |= byte >> wo;
                if wo > 0 {
                    self.buf[at + 1] |= byte << (8 - wo);
                }
            }
        }
        self.pos += whole * 8;
        let rest = (bits % 8) as u32;
        if rest > 0 {
            let mut r = BitReader::starting_at(src, end, start + whole * 8);
            let v = r.bits(rest)?;
            self.bits(v, rest)?;
        }
        Ok(())
    }

    /// Unsigned exp-Golomb code of order `k`.
    pub fn eg(&mut self, v: u64, k: u32) -> Result<(), BitError> {
        let y = v + (1u64 << k);
        let n = 64 - y.leading_zeros();
        for _ in 0..(n - 1 - k) {
            self.bit(false)?;
        }
        self.bits(y, n)
    }

    /// Signed (zig-zag) exp-Golomb code of order `k`.
    pub fn signed_eg(&mut self, v: i64, k: u32) -> Result<(), BitError> {
        self.eg(zigzag(v), k)
    }
}

/// Where coded bits go: a [`BitWriter`] into a caller's buffer, or a
/// [`BitCounter`] that only counts them. Every record of
/// [`crate::stream`] has one `write` generic over the sink, and its
/// `bit_len` is that `write` run on a counter, so the size a record
/// reports and the bits it writes cannot drift apart (the pattern of
/// postcard's `Flavor` and `serialized_size`).
pub trait BitSink {
    /// One bit.
    fn bit(&mut self, b: bool) -> Result<(), BitError>;
    /// The low `n ≤ 64` bits of `v`, MSB first.
    fn bits(&mut self, v: u64, n: u32) -> Result<(), BitError>;
    /// Unsigned exp-Golomb code of order `k`.
    fn eg(&mut self, v: u64, k: u32) -> Result<(), BitError>;
    /// Signed (zig-zag) exp-Golomb code of order `k`.
    fn signed_eg(&mut self, v: i64, k: u32) -> Result<(), BitError> {
        self.eg(zigzag(v), k)
    }
    /// `n` one-bits (a unary code's body).
    fn ones(&mut self, n: u32) -> Result<(), BitError> {
        for _ in 0..n {
            self.bit(true)?;
        }
        Ok(())
    }
}

impl BitSink for BitWriter<'_> {
    #[inline]
    fn bit(&mut self, b: bool) -> Result<(), BitError> {
        BitWriter::bit(self, b)
    }
    #[inline]
    fn bits(&mut self, v: u64, n: u32) -> Result<(), BitError> {
        BitWriter::bits(self, v, n)
    }
    #[inline]
    fn eg(&mut self, v: u64, k: u32) -> Result<(), BitError> {
        BitWriter::eg(self, v, k)
    }
}

/// A [`BitSink`] that counts the bits written to it and never refuses.
#[derive(Debug, Default, Clone, Copy)]
pub struct BitCounter {
    n: u32,
}

impl BitCounter {
    /// Bits counted.
    pub fn bits(&self) -> u32 {
        self.n
    }

    /// The bits `write` puts out (a write that only fails when its sink
    /// refuses, which a counter never does).
    #[inline]
    pub fn count(write: impl FnOnce(&mut Self) -> Result<(), BitError>) -> u32 {
        let mut c = Self::default();
        // A counter never refuses, so the write cannot fail.
        let _ = write(&mut c);
        c.n
    }
}

impl BitSink for BitCounter {
    #[inline]
    fn bit(&mut self, _: bool) -> Result<(), BitError> {
        self.n += 1;
        Ok(())
    }
    #[inline]
    fn bits(&mut self, _: u64, n: u32) -> Result<(), BitError> {
        self.n += n;
        Ok(())
    }
    #[inline]
    fn eg(&mut self, v: u64, k: u32) -> Result<(), BitError> {
        self.n += eg_len(v, k);
        Ok(())
    }
    #[inline]
    fn ones(&mut self, n: u32) -> Result<(), BitError> {
        self.n += n;
        Ok(())
    }
}

/// Zig-zag map: 0, −1, 1, −2, … → 0, 1, 2, 3, …
#[inline]
pub fn zigzag(v: i64) -> u64 {
    ((v << 1) ^ (v >> 63)) as u64
}

/// Inverse of [`zigzag`].
#[inline]
pub fn unzigzag(u: u64) -> i64 {
    ((u >> 1) as i64) ^ -((u & 1) as i64)
}

/// Length in bits of the unsigned exp-Golomb code of order `k` for `v`.
#[inline]
pub fn eg_len(v: u64, k: u32) -> u32 {
    let y = v + (1u64 << k);
    let n = 64 - y.leading_zeros();
    2 * n - 1 - k
}

/// Length in bits of the signed exp-Golomb code of order `k` for `v`.
#[inline]
pub fn signed_eg_len(v: i64, k: u32) -> u32 {
    eg_len(zigzag(v), k)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The reader as the format defines it: one bit at a time.
    struct Reference<'a>(BitReader<'a>);

    impl Reference<'_> {
        fn bits(&mut self, n: u32) -> Result<u64, BitError> {
            if self.0.remaining() < n as usize {
                return Err(BitError::UnexpectedEnd);
            }
            let mut v = 0u64;
            for _ in 0..n {
                v = (v << 1) | u64::from(self.0.bit()?);
            }
            Ok(v)
        }

        fn eg(&mut self, k: u32) -> Result<u64, BitError> {
            let mut zeros = 0u32;
            while !self.0.bit()? {
                zeros += 1;
                if zeros + k >= 63 {
                    return Err(BitError::CodeTooLong);
                }
            }
            let rest = self.bits(zeros + k)?;
            Ok(((1u64 << (zeros + k)) | rest) - (1u64 << k))
        }
    }

    proptest! {
        /// The byte-wise reads give the bit-by-bit reads' values, errors and
        /// positions on any bytes, from any offset, for any field sequence.
        #[test]
        fn bytewise_reads_are_the_bitwise_ones(
            buf in proptest::collection::vec(any::<u8>(), 0..24),
            cut in 0usize..200,
            skip in 0usize..9,
            ops in proptest::collection::vec((any::<bool>(), 0u32..=64), 1..40),
        ) {
            let bits = cut.min(buf.len() * 8);
            let mut fast = BitReader::with_bits(&buf, bits);
            let mut slow = Reference(BitReader::with_bits(&buf, bits));
            for _ in 0..skip.min(bits) {
                prop_assert_eq!(fast.bit(), slow.0.bit());
            }
            for (is_eg, n) in ops {
                let (a, b) = if n % 5 == 0 {
                    // A unary code of at most n / 2 ones.
                    let max = n / 2;
                    let mut k = 0;
                    let slow_u = loop {
                        if k == max {
                            break Ok(u64::from(k));
                        }
                        match slow.0.bit() {
                            Ok(true) => k += 1,
                            Ok(false) => break Ok(u64::from(k)),
                            Err(e) => break Err(e),
                        }
                    };
                    (fast.unary(max).map(u64::from), slow_u)
                } else if is_eg {
                    let k = n % 20;
                    (fast.eg(k), slow.eg(k))
                } else {
                    (fast.bits(n), slow.bits(n))
                };
                prop_assert_eq!(a, b);
                if a.is_err() {
                    break;
                }
                prop_assert_eq!(fast.position(), slow.0.position());
            }
        }

        /// A run of skipped codes stops where code-by-code skipping stops,
        /// at the same position, on any bytes from any offset; the codes
        /// it skipped read back as the reference reads them.
        #[test]
        fn a_skipped_run_is_code_by_code_skipping(
            buf in proptest::collection::vec(any::<u8>(), 0..24),
            cut in 0usize..200,
            from in 0usize..40,
            k in 0u32..16,
            n in 0usize..30,
        ) {
            let bits = cut.min(buf.len() * 8);
            let mut run = BitReader::starting_at(&buf, bits, from);
            let mut one = run.clone();
            let mut slow = Reference(run.clone());
            let skipped = run.skip_eg_run(k, n);
            let mut expect = 0;
            while expect < n && one.skip_short_eg(k) {
                expect += 1;
                prop_assert!(slow.eg(k).is_ok());
                prop_assert_eq!(slow.0.position(), one.position());
            }
            prop_assert_eq!(skipped, expect);
            prop_assert_eq!(run.position(), one.position());
        }

        /// On written codes a run skips exactly the codes before the first
        /// one longer than 32 bits.
        #[test]
        fn a_run_skips_written_codes_up_to_a_long_one(
            vals in proptest::collection::vec((any::<u64>(), 0u32..40), 0..20),
            k in 0u32..16,
            lead in 0u32..9,
        ) {
            let mut buf = [0u8; 400];
            let mut w = BitWriter::new(&mut buf);
            w.bits(0, lead).unwrap();
            let mut ends = std::vec::Vec::new();
            for &(v, shift) in &vals {
                w.eg(v >> (shift + 24), k).unwrap();
                ends.push(w.position());
            }
            let end = w.position();
            let mut r = BitReader::starting_at(&buf, end, lead as usize);
            let skipped = r.skip_eg_run(k, vals.len());
            let mut at = lead as usize;
            let mut expect = 0;
            for &e in &ends {
                if e - at > 32 {
                    break;
                }
                at = e;
                expect += 1;
            }
            prop_assert_eq!(skipped, expect);
            prop_assert_eq!(r.position(), at);
        }

        /// Writes read back, and the byte-wise writer's bytes are the
        /// bit-by-bit writer's.
        #[test]
        fn writes_read_back(fields in proptest::collection::vec((any::<u64>(), 0u32..=64, 0u32..12), 1..30)) {
            let mut a = [0u8; 600];
            let mut b = [0u8; 600];
            let mut fast = BitWriter::new(&mut a);
            let mut slow = BitWriter::new(&mut b);
            for &(v, n, k) in &fields {
                let v = if n == 64 { v } else { v & ((1u64 << n) - 1) };
                fast.bits(v, n).unwrap();
                for i in (0..n).rev() {
                    slow.bit((v >> i) & 1 == 1).unwrap();
                }
                let e = v >> 8;
                fast.eg(e, k).unwrap();
                slow.eg(e, k).unwrap();
            }
            let end = fast.position();
            prop_assert_eq!(end, slow.position());
            prop_assert_eq!(&a[..], &b[..]);
            let mut r = BitReader::with_bits(&a, end);
            for &(v, n, k) in &fields {
                let v = if n == 64 { v } else { v & ((1u64 << n) - 1) };
                prop_assert_eq!(r.bits(n), Ok(v));
                prop_assert_eq!(r.eg(k), Ok(v >> 8));
            }
            prop_assert_eq!(r.remaining(), 0);
        }
    }

    proptest! {
        /// `append_range` writes the bits a bit-by-bit copy writes, aligned
        /// or not.
        #[test]
        fn append_is_a_bit_copy(
            src in proptest::collection::vec(any::<u8>(), 0..20),
            lead in 0u32..20,
            bits in 0usize..170,
        ) {
            let mut a = [0u8; 48];
            let mut b = [0u8; 48];
            let mut fast = BitWriter::new(&mut a);
            let mut slow = BitWriter::new(&mut b);
            fast.bits(0x5_a5a5, lead).unwrap();
            slow.bits(0x5_a5a5, lead).unwrap();
            let from = (lead as usize * 3) % 11;
            fast.append_range(&src, from, bits).unwrap();
            let mut r = BitReader::starting_at(&src, bits, from);
            while r.remaining() > 0 {
                slow.bit(r.bit().unwrap()).unwrap();
            }
            prop_assert_eq!(fast.position(), slow.position());
            prop_assert_eq!(a, b);
        }
    }

    #[test]
    fn a_full_writer_writes_what_fits_then_refuses() {
        let mut buf = [0u8; 2];
        let mut w = BitWriter::new(&mut buf);
        w.bits(0b101, 3).unwrap();
        assert_eq!(w.bits(0xffff, 16), Err(BitError::BufferFull));
        assert_eq!(w.position(), 16);
        assert_eq!(buf, [0b1011_1111, 0xff]);
    }
}
