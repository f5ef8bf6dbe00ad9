//! A CAN-FD frame with an 11-bit identifier: at most 64 data bytes, and only
//! the lengths a DLC can express (0–8, 12, 16, 20, 24, 32, 48, 64).

/// Valid CAN-FD payload lengths, indexed by DLC.
pub const DLC_LEN: [u8; 16] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64];

/// Frame-level errors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum FrameError {
    /// Identifier above 0x7FF.
    #[error("identifier {0:#x} is not an 11-bit identifier")]
    BadId(u16),
    /// A length no DLC expresses.
    #[error("payload length {0} is not a valid CAN-FD length")]
    BadLength(usize),
}

/// The DLC for a valid length.
pub fn dlc_for_len(len: usize) -> Option<u8> {
    DLC_LEN
        .iter()
        .position(|&l| usize::from(l) == len)
        .map(|d| d as u8)
}

/// The smallest valid length ≥ `len` (`None` above 64).
pub fn round_up_len(len: usize) -> Option<usize> {
    DLC_LEN.iter().map(|&l| usize::from(l)).find(|&l| l >= len)
}

/// An 11-bit-identifier CAN-FD frame with bit-rate switching.
#[derive(Clone, Copy, PartialEq, Eq)]
// Word-aligned: a copy of a frame is then a word copy on a Cortex-M, not
// the byte loop an align-2 struct gets (a joint's control frame cost 670
// instructions in copies alone).
#[repr(align(4))]
pub struct FdFrame {
    id: u16,
    len: u8,
    data: [u8; 64],
}

impl core::fmt::Debug for FdFrame {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "FdFrame({:03X}#", self.id)?;
        for b in self.data() {
            write!(f, "{b:02X}")?;
        }
        write!(f, ")")
    }
}

impl FdFrame {
    /// An empty frame (identifier 0, no payload): a buffer for
    /// [`Self::set`].
    pub const EMPTY: Self = Self {
        id: 0,
        len: 0,
        data: [0; 64],
    };

    /// A frame; `data.len()` must be a valid CAN-FD length.
    pub fn new(id: u16, data: &[u8]) -> Result<Self, FrameError> {
        let mut f = Self::EMPTY;
        f.set(id, data)?;
        Ok(f)
    }

    /// Makes this frame [`Self::new`]`(id, data)` in place; on error it is
    /// unchanged. A drive that takes frames from its CAN controller fills
    /// one buffer: a frame returned by value is copied at least once more,
    /// a pass over 68 bytes per received frame on a Cortex-M.
    pub fn set(&mut self, id: u16, data: &[u8]) -> Result<(), FrameError> {
        if id > 0x7FF {
            return Err(FrameError::BadId(id));
        }
        dlc_for_len(data.len()).ok_or(FrameError::BadLength(data.len()))?;
        // Past the length the payload is zero (`PartialEq` compares all
        // 64 bytes): one aligned clear, then the copy.
        self.data = [0; 64];
        self.data[..data.len()].copy_from_slice(data);
        self.id = id;
        self.len = data.len() as u8;
        Ok(())
    }

    /// A frame whose payload is `data` zero-padded to the next valid length.
    pub fn padded(id: u16, data: &[u8]) -> Result<Self, FrameError> {
        let len = round_up_len(data.len()).ok_or(FrameError::BadLength(data.len()))?;
        let mut d = [0u8; 64];
        d[..data.len()].copy_from_slice(data);
        Self::new(id, &d[..len])
    }

    /// The identifier (0 ..= 0x7FF).
    pub fn id(&self) -> u16 {
        self.id
    }

    /// The payload.
    pub fn data(&self) -> &[u8] {
        &self.data[..usize::from(self.len)]
    }

    /// The DLC code.
    pub fn dlc(&self) -> u8 {
        dlc_for_len(usize::from(self.len)).unwrap_or(15)
    }
}
