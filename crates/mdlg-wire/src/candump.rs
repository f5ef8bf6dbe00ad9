//! candump log lines: `(sec.usec) can0 123##1AABB…` for CAN-FD frames (the
//! digit after `##` is the FD flags nibble: 1 = bit-rate switch), as read by
//! can-utils (`canplayer`, `log2asc`) and python-can.

use crate::frame::{FdFrame, FrameError};

/// Log-line errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum CandumpError {
    /// Not `(sec.usec) iface frame`.
    #[error("line is not `(sec.usec) iface id##flags data`")]
    Syntax,
    /// Bad time stamp.
    #[error("bad time stamp")]
    Time,
    /// Bad identifier.
    #[error("bad identifier")]
    Id,
    /// A classical frame (`#` not `##`): not an MDLg frame.
    #[error("classical CAN frame; MDLg frames are CAN FD")]
    NotFd,
    /// Bad hex data.
    #[error("bad hex data")]
    Hex,
    /// Invalid frame.
    #[error("frame: {0}")]
    Frame(#[from] FrameError),
}

fn hex(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    }
}

/// Parses one line into (time \[µs\], interface name, frame).
pub fn parse_line(line: &str) -> Result<(u64, &str, FdFrame), CandumpError> {
    let line = line.trim();
    let rest = line.strip_prefix('(').ok_or(CandumpError::Syntax)?;
    let (ts, rest) = rest.split_once(')').ok_or(CandumpError::Syntax)?;
    let (sec, usec) = ts.split_once('.').ok_or(CandumpError::Time)?;
    if usec.len() != 6 {
        return Err(CandumpError::Time);
    }
    let sec: u64 = sec.parse().map_err(|_| CandumpError::Time)?;
    let usec: u64 = usec.parse().map_err(|_| CandumpError::Time)?;
    let t = sec
        .checked_mul(1_000_000)
        .and_then(|s| s.checked_add(usec))
        .ok_or(CandumpError::Time)?;
    let mut parts = rest.split_whitespace();
    let iface = parts.next().ok_or(CandumpError::Syntax)?;
    let frame = parts.next().ok_or(CandumpError::Syntax)?;
    if parts.next().is_some() {
        return Err(CandumpError::Syntax);
    }
    let (id, data) = frame.split_once('#').ok_or(CandumpError::Syntax)?;
    let data = data.strip_prefix('#').ok_or(CandumpError::NotFd)?;
    if id.is_empty() || id.len() > 3 {
        return Err(CandumpError::Id);
    }
    let id = u16::from_str_radix(id, 16).map_err(|_| CandumpError::Id)?;
    let b = data.as_bytes();
    if b.is_empty() || hex(b[0]).is_none() {
        return Err(CandumpError::Hex);
    }
    let payload = &b[1..];
    if payload.len() % 2 != 0 || payload.len() > 128 {
        return Err(CandumpError::Hex);
    }
    let mut buf = [0u8; 64];
    for (i, pair) in payload.chunks(2).enumerate() {
        let (h, l) = (
            hex(pair[0]).ok_or(CandumpError::Hex)?,
            hex(pair[1]).ok_or(CandumpError::Hex)?,
        );
        buf[i] = h << 4 | l;
    }
    Ok((t, iface, FdFrame::new(id, &buf[..payload.len() / 2])?))
}

/// Writes one line (without newline) for `f` at `t_us` on `iface`.
pub fn write_line(
    out: &mut impl core::fmt::Write,
    t_us: u64,
    iface: &str,
    f: &FdFrame,
) -> core::fmt::Result {
    write!(
        out,
        "({}.{:06}) {} {:03X}##1",
        t_us / 1_000_000,
        t_us % 1_000_000,
        iface,
        f.id()
    )?;
    for b in f.data() {
        write!(out, "{b:02X}")?;
    }
    Ok(())
}
