//! A Linux SocketCAN adapter (feature `socketcan`): the same frames the
//! emulator carries, on a real CAN-FD interface (`can0`, or `vcan0` where
//! the vcan module exists). Master and joint code that talk through
//! [`crate::Bus`] talk through a [`Port`] the same way: `send` a frame,
//! `try_recv` what arrived.

use mdlg_wire::FdFrame;
use socketcan::{CanAnyFrame, CanFdFrame, CanFdSocket, EmbeddedFrame, Id, Socket, StandardId};

/// Adapter errors.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PortError {
    /// The socket failed.
    #[error("socketcan: {0}")]
    Io(#[from] std::io::Error),
    /// A frame the MDLg format does not use (extended id, remote frame,
    /// classical frame with an FD-only length).
    #[error("frame not representable: {0}")]
    Unsupported(&'static str),
}

/// A raw CAN-FD socket bound to one interface, non-blocking.
pub struct Port {
    sock: CanFdSocket,
}

impl Port {
    /// Opens `iface` (for example `can0`).
    pub fn open(iface: &str) -> Result<Self, PortError> {
        let sock = CanFdSocket::open(iface)?;
        sock.set_nonblocking(true)?;
        Ok(Self { sock })
    }

    /// Sends one frame with bit-rate switching.
    pub fn send(&self, f: &FdFrame) -> Result<(), PortError> {
        let id = StandardId::new(f.id()).ok_or(PortError::Unsupported("identifier"))?;
        let mut frame = <CanFdFrame as EmbeddedFrame>::new(id, f.data())
            .ok_or(PortError::Unsupported("payload"))?;
        frame.set_brs(true);
        self.sock.write_frame(&frame)?;
        Ok(())
    }

    /// The next received frame, if one is waiting.
    pub fn try_recv(&self) -> Result<Option<FdFrame>, PortError> {
        match self.sock.read_frame() {
            Ok(f) => to_fd(&f).map(Some),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(None),
            Err(e) => Err(e.into()),
        }
    }
}

fn to_fd(f: &CanAnyFrame) -> Result<FdFrame, PortError> {
    let (id, data) = match f {
        CanAnyFrame::Fd(f) => (f.id(), f.data()),
        CanAnyFrame::Normal(f) => (f.id(), f.data()),
        CanAnyFrame::Remote(_) => return Err(PortError::Unsupported("remote frame")),
        CanAnyFrame::Error(_) => return Err(PortError::Unsupported("error frame")),
    };
    let Id::Standard(id) = id else {
        return Err(PortError::Unsupported("extended identifier"));
    };
    FdFrame::new(id.as_raw(), data).map_err(|_| PortError::Unsupported("length"))
}
