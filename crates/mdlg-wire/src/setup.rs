//! Setup transfer: a block of bytes that must reach the joints before motion
//! (an alphabet of learned or grown atoms, a configuration), carried in
//! several frames with an integrity check. Layout in `docs/wire-format.md`
//! (§Setup transfer).
//!
//! Identifier [`ID_SETUP`] (`0x080`: after time sync, before the segment
//! stream). A transfer is a descriptor chunk (index 0) that gives the length,
//! the CRC-32 (IEEE 802.3 / ISO-HDLC, [`SETUP_CRC`]) and a content code,
//! then data chunks 1, 2, … of up to [`CHUNK_DATA`] bytes in order.
//! [`SetupReader`] reassembles into a caller-owned buffer, sans-IO and
//! allocation-free: a chunk ahead of the next expected one is refused and
//! changes nothing, a repetition is ignored, and the data is handed out only
//! once the CRC over all of it matches.

use crate::frame::{round_up_len, FdFrame, FrameError};

/// The transfer's CRC-32 (IEEE 802.3 / ISO-HDLC: reflected, polynomial
/// 0x04C11DB7, initial and final XOR 0xFFFFFFFF), from the `crc` crate with
/// one 256-entry table (1 KiB of flash): a joint checks a few hundred bytes
/// once, so a slice-by-16 table (16 KiB, `crc32fast`'s) would not pay.
pub const SETUP_CRC: crc::Crc<u32, crc::Table<1>> =
    crc::Crc::<u32, crc::Table<1>>::new(&crc::CRC_32_ISO_HDLC);

/// Setup transfer identifier.
pub const ID_SETUP: u16 = 0x080;
/// Data bytes in a full data chunk (64 − 3 header bytes).
pub const CHUNK_DATA: usize = 61;
/// Largest transfer: 65,535 data chunks.
pub const MAX_SETUP_BYTES: usize = CHUNK_DATA * 0xFFFF;

/// One setup frame, decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SetupChunk<'a> {
    /// Chunk 0: what follows.
    Descriptor {
        /// Transfer number (a new number starts a new transfer).
        transfer: u8,
        /// Data bytes in the transfer.
        len: u32,
        /// CRC-32 of the data.
        crc: u32,
        /// What the data is (application-defined; 1: the paper's grown atoms, f32).
        content: u8,
    },
    /// A data chunk, index ≥ 1; `data` includes any zero padding of the frame.
    Data {
        /// Transfer number.
        transfer: u8,
        /// Chunk index, from 1.
        index: u16,
        /// The frame's bytes after the header.
        data: &'a [u8],
    },
}

/// Why a setup frame or transfer was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum SetupError {
    /// Wrong identifier or a payload too short for its chunk.
    #[error("not a setup frame of a valid length")]
    BadFrame,
    /// A transfer longer than the reader's buffer or [`MAX_SETUP_BYTES`].
    #[error("transfer of {len} bytes, room for {room}")]
    TooLong {
        /// Announced length.
        len: u32,
        /// Buffer size.
        room: usize,
    },
    /// A data chunk for no transfer, or for another transfer than the announced one.
    #[error("data chunk without its descriptor")]
    NoDescriptor,
    /// A chunk ahead of the next expected one (a chunk was lost).
    #[error("setup chunk {found}, expected {expected}")]
    BadSequence {
        /// Next expected index.
        expected: u16,
        /// Received index.
        found: u16,
    },
    /// A data chunk of the wrong length, or non-zero padding after the data.
    #[error("setup chunk {0}: wrong length or non-zero padding")]
    BadChunk(u16),
    /// The CRC over the reassembled data does not match: the transfer is discarded.
    #[error("setup transfer CRC {found:#010x}, expected {expected:#010x}")]
    Integrity {
        /// CRC from the descriptor.
        expected: u32,
        /// CRC of the data received.
        found: u32,
    },
}

/// Decodes a setup frame.
pub fn decode_chunk(f: &FdFrame) -> Result<SetupChunk<'_>, SetupError> {
    decode_chunk_with(f, 0)
}

/// [`decode_chunk`] of a frame whose last `trailer` bytes are the secured
/// mode's (`mdlg_wire::msg::decode_with`); a secured descriptor is 12 bytes
/// then zeros up to the trailer.
pub fn decode_chunk_with(f: &FdFrame, trailer: usize) -> Result<SetupChunk<'_>, SetupError> {
    let all = f.data();
    let Some(len) = all.len().checked_sub(trailer) else {
        return Err(SetupError::BadFrame);
    };
    let mut d = &all[..len];
    if trailer > 0 && d.len() >= 12 && d[1] == 0 && d[2] == 0 {
        if d[12..].iter().any(|&b| b != 0) {
            return Err(SetupError::BadFrame);
        }
        d = &d[..12];
    }
    if f.id() != ID_SETUP || d.len() < 4 {
        return Err(SetupError::BadFrame);
    }
    let transfer = d[0];
    let index = u16::from_le_bytes([d[1], d[2]]);
    if index == 0 {
        if d.len() != 12 {
            return Err(SetupError::BadFrame);
        }
        Ok(SetupChunk::Descriptor {
            transfer,
            len: u32::from_le_bytes([d[3], d[4], d[5], d[6]]),
            crc: u32::from_le_bytes([d[7], d[8], d[9], d[10]]),
            content: d[11],
        })
    } else {
        Ok(SetupChunk::Data {
            transfer,
            index,
            data: &d[3..],
        })
    }
}

/// Encodes one chunk (a data chunk's bytes zero-padded to a valid length).
pub fn encode_chunk(c: &SetupChunk<'_>) -> Result<FdFrame, FrameError> {
    let mut d = [0u8; 64];
    match *c {
        SetupChunk::Descriptor {
            transfer,
            len,
            crc,
            content,
        } => {
            d[0] = transfer;
            d[3..7].copy_from_slice(&len.to_le_bytes());
            d[7..11].copy_from_slice(&crc.to_le_bytes());
            d[11] = content;
            FdFrame::new(ID_SETUP, &d[..12])
        }
        SetupChunk::Data {
            transfer,
            index,
            data,
        } => {
            if index == 0 || data.is_empty() || data.len() > CHUNK_DATA {
                return Err(FrameError::BadLength(data.len()));
            }
            d[0] = transfer;
            d[1..3].copy_from_slice(&index.to_le_bytes());
            d[3..3 + data.len()].copy_from_slice(data);
            FdFrame::padded(ID_SETUP, &d[..3 + data.len()])
        }
    }
}

/// Packs `data` as transfer `transfer` with content code `content`: the
/// descriptor, then the data chunks, each handed to `emit`. Returns the
/// number of frames.
pub fn pack_setup(
    transfer: u8,
    content: u8,
    data: &[u8],
    emit: impl FnMut(FdFrame),
) -> Result<usize, FrameError> {
    pack_setup_with(transfer, content, data, 0, emit)
}

/// [`pack_setup`] for the secured mode: every frame ends in `trailer` zero
/// bytes for `mdlg-secure` to fill, so data chunks carry
/// `CHUNK_DATA − trailer` bytes; read back with
/// [`SetupReader::on_frame_with`].
pub fn pack_setup_with(
    transfer: u8,
    content: u8,
    data: &[u8],
    trailer: usize,
    mut emit: impl FnMut(FdFrame),
) -> Result<usize, FrameError> {
    let chunk_len = CHUNK_DATA
        .checked_sub(trailer)
        .filter(|&c| c > 0)
        .ok_or(FrameError::BadLength(trailer))?;
    if data.len() > chunk_len * 0xFFFF {
        return Err(FrameError::BadLength(data.len()));
    }
    emit(encode_chunk_with(
        &SetupChunk::Descriptor {
            transfer,
            len: data.len() as u32,
            crc: SETUP_CRC.checksum(data),
            content,
        },
        trailer,
    )?);
    let mut n = 1;
    for (i, chunk) in data.chunks(chunk_len).enumerate() {
        emit(encode_chunk_with(
            &SetupChunk::Data {
                transfer,
                index: (i + 1) as u16,
                data: chunk,
            },
            trailer,
        )?);
        n += 1;
    }
    Ok(n)
}

/// [`encode_chunk`] followed by `trailer` zero bytes, at the next valid
/// length.
pub fn encode_chunk_with(c: &SetupChunk<'_>, trailer: usize) -> Result<FdFrame, FrameError> {
    let plain = encode_chunk(c)?;
    if trailer == 0 {
        return Ok(plain);
    }
    let n = match c {
        SetupChunk::Descriptor { .. } => 12,
        SetupChunk::Data { data, .. } => 3 + data.len(),
    };
    let len = round_up_len(n + trailer).ok_or(FrameError::BadLength(n + trailer))?;
    let mut d = [0u8; 64];
    d[..n].copy_from_slice(&plain.data()[..n]);
    FdFrame::new(ID_SETUP, &d[..len])
}

/// What [`SetupReader::on_frame`] made of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress {
    /// Accepted; `received` of `total` data bytes are in.
    Partial {
        /// Bytes received.
        received: usize,
        /// Bytes announced.
        total: usize,
    },
    /// A repetition of a chunk already accepted; nothing changed.
    Duplicate,
    /// The transfer is complete and its CRC matches: the data is in
    /// [`SetupReader::data`].
    Complete {
        /// Transfer number.
        transfer: u8,
        /// Content code.
        content: u8,
        /// Bytes.
        len: usize,
    },
}

#[derive(Debug, Clone, Copy)]
struct Pending {
    transfer: u8,
    len: usize,
    crc: u32,
    content: u8,
    next: u16,
    received: usize,
}

/// Reassembles setup transfers into a caller-owned buffer `B`: a borrowed
/// slice (`&mut [u8]`, host tools) or an array the reader owns (`[u8; N]`,
/// a joint that keeps the reader in its state).
#[derive(Debug, Clone)]
pub struct SetupReader<B> {
    buf: B,
    pending: Option<Pending>,
    done: Option<(u8, u8, usize)>,
}

impl<B: AsRef<[u8]> + AsMut<[u8]>> SetupReader<B> {
    /// A reader that holds transfers of up to `buf.len()` bytes.
    pub fn new(buf: B) -> Self {
        Self {
            buf,
            pending: None,
            done: None,
        }
    }

    /// The last complete, checked transfer: (transfer, content, data).
    pub fn data(&self) -> Option<(u8, u8, &[u8])> {
        self.done.map(|(t, c, n)| (t, c, &self.buf.as_ref()[..n]))
    }

    /// Feeds one setup frame. On error nothing already accepted changes,
    /// except that a CRC mismatch discards the transfer (it must be sent again).
    pub fn on_frame(&mut self, f: &FdFrame) -> Result<Progress, SetupError> {
        self.on_frame_with(f, 0)
    }

    /// [`Self::on_frame`] for a frame whose last `trailer` bytes are the
    /// secured mode's (already checked).
    pub fn on_frame_with(&mut self, f: &FdFrame, trailer: usize) -> Result<Progress, SetupError> {
        match decode_chunk_with(f, trailer)? {
            SetupChunk::Descriptor {
                transfer,
                len,
                crc,
                content,
            } => {
                if let Some(p) = &self.pending {
                    if p.transfer == transfer && p.len == len as usize && p.crc == crc {
                        return Ok(Progress::Duplicate);
                    }
                }
                if matches!(self.done, Some((t, _, n)) if t == transfer && n == len as usize)
                    && self.pending.is_none()
                {
                    return Ok(Progress::Duplicate);
                }
                let room = self.buf.as_ref().len().min(MAX_SETUP_BYTES);
                if len as usize > room {
                    return Err(SetupError::TooLong { len, room });
                }
                self.pending = Some(Pending {
                    transfer,
                    len: len as usize,
                    crc,
                    content,
                    next: 1,
                    received: 0,
                });
                self.done = None;
                self.finish_if_complete()
            }
            SetupChunk::Data {
                transfer,
                index,
                data,
            } => {
                let Some(p) = self.pending else {
                    return match self.done {
                        Some((t, _, _)) if t == transfer => Ok(Progress::Duplicate),
                        _ => Err(SetupError::NoDescriptor),
                    };
                };
                if p.transfer != transfer {
                    return Err(SetupError::NoDescriptor);
                }
                if index < p.next {
                    return Ok(Progress::Duplicate);
                }
                if index > p.next {
                    return Err(SetupError::BadSequence {
                        expected: p.next,
                        found: index,
                    });
                }
                // Secured chunks leave the trailer's bytes: shorter chunks.
                let want = (p.len - p.received).min(CHUNK_DATA - trailer);
                // The frame must be the shortest valid length that holds the
                // chunk (and the trailer), and everything after the data zero.
                let frame_len = round_up_len(3 + want + trailer).unwrap_or(64) - trailer;
                if want == 0 || data.len() + 3 != frame_len || data[want..].iter().any(|&b| b != 0)
                {
                    return Err(SetupError::BadChunk(index));
                }
                self.buf.as_mut()[p.received..p.received + want].copy_from_slice(&data[..want]);
                self.pending = Some(Pending {
                    next: p.next + 1,
                    received: p.received + want,
                    ..p
                });
                self.finish_if_complete()
            }
        }
    }

    fn finish_if_complete(&mut self) -> Result<Progress, SetupError> {
        let p = self.pending.expect("a pending transfer");
        if p.received < p.len {
            return Ok(Progress::Partial {
                received: p.received,
                total: p.len,
            });
        }
        self.pending = None;
        let found = SETUP_CRC.checksum(&self.buf.as_ref()[..p.len]);
        if found != p.crc {
            return Err(SetupError::Integrity {
                expected: p.crc,
                found,
            });
        }
        self.done = Some((p.transfer, p.content, p.len));
        Ok(Progress::Complete {
            transfer: p.transfer,
            content: p.content,
            len: p.len,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    extern crate std;
    use std::vec::Vec;

    fn frames(data: &[u8]) -> Vec<FdFrame> {
        let mut v = Vec::new();
        pack_setup(7, 1, data, |f| v.push(f)).unwrap();
        v
    }

    #[test]
    fn crc32_check_value_and_agreement_with_crc32fast() {
        assert_eq!(SETUP_CRC.checksum(b"123456789"), 0xCBF4_3926);
        // The same CRC as the zlib / IEEE one `crc32fast` computes, on
        // lengths that cross the table's and crc32fast's block boundaries.
        let data: Vec<u8> = (0..1000u32).map(|i| (i * 37 % 251) as u8).collect();
        for n in [0, 1, 15, 16, 17, 63, 64, 196, 1000] {
            let mut h = crc32fast::Hasher::new();
            h.update(&data[..n]);
            assert_eq!(SETUP_CRC.checksum(&data[..n]), h.finalize(), "{n} bytes");
        }
    }

    #[test]
    fn transfers_reassemble_and_survive_loss_repeats_and_corruption() {
        for len in [0usize, 1, 60, 61, 62, 200, 1000] {
            let data: Vec<u8> = (0..len).map(|i| (i * 37 % 251) as u8).collect();
            let fr = frames(&data);
            assert_eq!(fr.len(), 1 + len.div_ceil(CHUNK_DATA));
            let mut buf = [0u8; 1024];
            let mut rd = SetupReader::new(&mut buf);
            let mut last = None;
            for (i, f) in fr.iter().enumerate() {
                if i == 2 && fr.len() > 3 {
                    // Chunk 3 before chunk 2: refused, nothing changes.
                    assert!(matches!(
                        rd.on_frame(&fr[3]),
                        Err(SetupError::BadSequence { .. })
                    ));
                }
                last = Some(rd.on_frame(f).unwrap());
                if i >= 1 {
                    assert_eq!(rd.on_frame(f).unwrap(), Progress::Duplicate);
                }
            }
            assert_eq!(
                last.unwrap(),
                Progress::Complete {
                    transfer: 7,
                    content: 1,
                    len
                }
            );
            assert_eq!(rd.data().unwrap().2, &data[..]);
            // One flipped data bit: the CRC catches it.
            if len > 0 {
                let mut buf = [0u8; 1024];
                let mut rd = SetupReader::new(&mut buf);
                let k = fr.len() - 1;
                let mut d = fr[k].data().to_vec();
                d[3] ^= 0x10;
                let bad = FdFrame::new(ID_SETUP, &d).unwrap();
                let mut res = Ok(Progress::Duplicate);
                for (i, f) in fr.iter().enumerate() {
                    res = rd.on_frame(if i == k { &bad } else { f });
                }
                assert!(matches!(res, Err(SetupError::Integrity { .. })), "{len}");
                assert!(rd.data().is_none());
            }
        }
    }

    #[test]
    fn oversized_and_orphan_chunks_are_typed_errors() {
        let data = [1u8; 300];
        let fr = frames(&data);
        let mut small = [0u8; 100];
        let mut rd = SetupReader::new(&mut small);
        assert!(matches!(
            rd.on_frame(&fr[0]),
            Err(SetupError::TooLong { .. })
        ));
        assert_eq!(rd.on_frame(&fr[1]), Err(SetupError::NoDescriptor));
        let other = FdFrame::new(0x081, &[0u8; 12]).unwrap();
        assert_eq!(rd.on_frame(&other), Err(SetupError::BadFrame));
        // Non-zero padding after the last chunk's data.
        let mut buf = [0u8; 400];
        let mut rd = SetupReader::new(&mut buf);
        for f in &fr[..fr.len() - 1] {
            rd.on_frame(f).unwrap();
        }
        let mut d = fr[fr.len() - 1].data().to_vec();
        let l = d.len();
        d[l - 1] = 0xAA;
        let bad = FdFrame::new(ID_SETUP, &d).unwrap();
        assert!(matches!(rd.on_frame(&bad), Err(SetupError::BadChunk(_))));
        // The good copy still completes it.
        assert!(matches!(
            rd.on_frame(&fr[fr.len() - 1]),
            Ok(Progress::Complete { .. })
        ));
    }
}
