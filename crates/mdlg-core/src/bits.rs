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
        let mut v = 0u64;
        for _ in 0..n {
            v = (v << 1) | u64::from(self.bit()?);
        }
        Ok(v)
    }

    /// Unsigned exp-Golomb code of order `k`.
    pub fn eg(&mut self, k: u32) -> Result<u64, BitError> {
        let mut zeros = 0u32;
        while !self.bit()? {
            zeros += 1;
            if zeros + k >= 63 {
                return Err(BitError::CodeTooLong);
            }
        }
        let rest = self.bits(zeros + k)?;
        Ok(((1u64 << (zeros + k)) | rest) - (1u64 << k))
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
        for i in (0..n).rev() {
            self.bit((v >> i) & 1 == 1)?;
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
