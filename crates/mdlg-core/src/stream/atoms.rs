//! Learned atoms: a small alphabet of bubble combinations the joints hold
//! beforehand (sent as setup traffic), that blocks may use instead of
//! bubbles ([`LearnedAtoms`]).

use super::StreamError;
/// Bubbles an atom is defined on (the first 12; the format's `B`).
pub const ATOM_BUBBLES: usize = 12;
const _: () = assert!(ATOM_BUBBLES <= crate::poly::MAX_BUBBLES);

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
    pub coef: [[f64; ATOM_BUBBLES]; MAX_ATOMS],
}

impl LearnedAtoms {
    /// Bytes of the serialised alphabet.
    pub const fn byte_len(k: usize) -> usize {
        4 + 4 * k * ATOM_BUBBLES
    }

    /// Bytes of the largest alphabet ([`MAX_ATOMS`] atoms): the buffer a
    /// joint needs for the setup transfer.
    pub const MAX_BYTES: usize = Self::byte_len(MAX_ATOMS);

    /// Serialises: `tag, r, k, ATOM_BUBBLES`, then `k × ATOM_BUBBLES` f32
    /// little-endian. Returns the bytes written, or `None` if `out` is short.
    pub fn to_bytes(&self, out: &mut [u8]) -> Option<usize> {
        let k = usize::from(self.k).min(MAX_ATOMS);
        let n = Self::byte_len(k);
        if out.len() < n {
            return None;
        }
        out[..4].copy_from_slice(&[self.tag, self.r, k as u8, ATOM_BUBBLES as u8]);
        for (m, a) in self.coef[..k].iter().enumerate() {
            for (i, &v) in a.iter().enumerate() {
                let o = 4 + 4 * (m * ATOM_BUBBLES + i);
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
        if r > 2 || ku == 0 || ku > MAX_ATOMS || usize::from(nb) != ATOM_BUBBLES {
            return Err(StreamError::BadAtoms);
        }
        if b.len() != Self::byte_len(ku) {
            return Err(StreamError::BadAtoms);
        }
        let mut coef = [[0.0; ATOM_BUBBLES]; MAX_ATOMS];
        for (m, a) in coef[..ku].iter_mut().enumerate() {
            for (i, v) in a.iter_mut().enumerate() {
                let o = 4 + 4 * (m * ATOM_BUBBLES + i);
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
