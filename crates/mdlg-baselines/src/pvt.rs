//! The PVT record, the industrial baseline both `mdlg compare`
//! (`baselines`, per-joint knots) and the `circle` experiment (knots common
//! to all joints, six records per frame) send: 8 bytes, little-endian,
//! position i32 in 10 nrad, velocity i24 in µrad/s, time u8 in ms to the
//! previous knot.

/// PVT position unit \[rad\].
pub const PVT_P_UNIT: f64 = 1e-8;
/// PVT velocity unit \[rad/s\].
pub const PVT_V_UNIT: f64 = 1e-6;

/// One joint's knot: position, velocity and time since the previous knot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PvtRecord {
    /// Position in [`PVT_P_UNIT`].
    pub p: i32,
    /// Velocity in [`PVT_V_UNIT`], 24 bits signed.
    pub v: i32,
    /// Time from the previous record \[ms\] (0 in the first).
    pub dt_ms: u8,
}

impl PvtRecord {
    /// The 8 wire bytes.
    pub fn bytes(&self) -> [u8; 8] {
        let mut b = [0u8; 8];
        b[..4].copy_from_slice(&self.p.to_le_bytes());
        b[4..7].copy_from_slice(&self.v.to_le_bytes()[..3]);
        b[7] = self.dt_ms;
        b
    }
    /// A record from its first 8 bytes, or None for padding (time 0 after
    /// the first record) or fewer than 8 bytes.
    pub fn from_bytes(b: &[u8], first: bool) -> Option<Self> {
        let b: &[u8; 8] = b.get(..8)?.try_into().ok()?;
        let dt_ms = b[7];
        if dt_ms == 0 && !first {
            return None;
        }
        let v = i32::from_le_bytes([b[4], b[5], b[6], 0]);
        Some(Self {
            p: i32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            v: (v << 8) >> 8,
            dt_ms,
        })
    }

    /// The record nearest to `p` \[rad\] and `v` \[rad/s\], saturated to the
    /// fields' ranges.
    pub fn saturating(p: f64, v: f64, dt_ms: u8) -> Self {
        let p = (p / PVT_P_UNIT)
            .round()
            .clamp(i32::MIN as f64, i32::MAX as f64) as i32;
        let v = (v / PVT_V_UNIT)
            .round()
            .clamp(-(1 << 23) as f64, ((1 << 23) - 1) as f64) as i32;
        Self { p, v, dt_ms }
    }

    /// Position \[rad\] and velocity \[rad/s\].
    pub fn values(&self) -> (f64, f64) {
        (
            f64::from(self.p) * PVT_P_UNIT,
            f64::from(self.v) * PVT_V_UNIT,
        )
    }
}
