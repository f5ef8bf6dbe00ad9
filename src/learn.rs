//! Learned motion atoms: the paper's idea, done so that they pay.
//!
//! The paper grows one sampled waveform per joint and never counts it. Here
//! atoms are learned once, from one or many trajectories, as the principal
//! shapes of the bubble parts of their encoded segments (a thin SVD with
//! faer of the unit-normalised bubble-coefficient vectors), so that each
//! atom is a fixed combination of the bubble basis: it vanishes at both
//! ends to the continuity order (joins stay exactly C0/C1/C2), the joint
//! evaluates it with its ordinary polynomial code, and the alphabet is
//! small (4 bytes + 48 bytes per atom as f32). It travels once as a setup
//! transfer (content code [`SETUP_LEARNED_ATOMS`]) and is counted; the
//! encoder uses an atom block only where it takes fewer bits than bubbles,
//! and [`encode_with_atoms`] drops the alphabet when the stream plus its
//! setup transfer would not be shorter than the stream without it.

use mdlg_core::encoder::{encode, EncodeError, Encoded, EncoderParams};
use mdlg_core::poly::Continuity;
use mdlg_core::stream::ATOM_BUBBLES as MAX_BUBBLES;
use mdlg_core::stream::{member_iter, LearnedAtoms, MAX_ATOMS};
use mdlg_core::Trajectory;

pub use mdlg_core::stream::SETUP_LEARNED_ATOMS;

/// Why atoms could not be learned.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LearnError {
    /// Encoding a training trajectory failed.
    #[error("encoding a training trajectory: {0}")]
    Encode(#[from] EncodeError),
    /// Atoms outside 1 ..= 4.
    #[error("{0} atoms: 1 ..= {MAX_ATOMS}")]
    BadCount(usize),
    /// The training trajectories have no segment with bubbles to learn from.
    #[error("no segment with bubble terms in the training trajectories")]
    NothingToLearn,
    /// The SVD did not converge.
    #[error("SVD failed")]
    Svd,
}

/// Learns `k` atoms for continuity `cont` from `trajs`, each encoded at
/// `tol` with the default encoder. Returns the alphabet (values rounded to
/// f32, as they travel) and the singular values of all components, largest
/// first (how much of the shapes the first `k` capture).
pub fn learn(
    trajs: &[Trajectory],
    tol: f64,
    cont: Continuity,
    k: usize,
    tag: u8,
) -> Result<(LearnedAtoms, Vec<f64>), LearnError> {
    if !(1..=MAX_ATOMS).contains(&k) {
        return Err(LearnError::BadCount(k));
    }
    let r = cont.order();
    let mut rows: Vec<[f64; MAX_BUBBLES]> = Vec::new();
    for tr in trajs {
        let enc = encode(
            tr,
            &EncoderParams {
                tol,
                continuity: cont,
                ..EncoderParams::default()
            },
        )?;
        let cfg = enc.start.config;
        for row in &enc.rows {
            for j in member_iter(row.members, cfg.joints) {
                let b = &row.blocks[j];
                let n = usize::from(b.n);
                // Atoms live on the first ATOM_BUBBLES bubbles only.
                if b.atoms || n <= r + 1 || n > r + 1 + MAX_BUBBLES {
                    continue;
                }
                let mut v = [0.0; MAX_BUBBLES];
                for (o, &z) in v.iter_mut().zip(&b.z[r + 1..n]) {
                    *o = z as f64;
                }
                let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
                if norm > 0.0 {
                    v.iter_mut().for_each(|x| *x /= norm);
                    rows.push(v);
                }
            }
        }
    }
    if rows.len() < k {
        return Err(LearnError::NothingToLearn);
    }
    let m = faer::Mat::<f64>::from_fn(rows.len(), MAX_BUBBLES, |i, j| rows[i][j]);
    let svd = m.thin_svd().map_err(|_| LearnError::Svd)?;
    let v = svd.V();
    let s = svd.S().column_vector();
    let sv: Vec<f64> = (0..s.nrows()).map(|i| s[i]).collect();
    let mut coef = [[0.0; MAX_BUBBLES]; MAX_ATOMS];
    for (a, atom) in coef.iter_mut().enumerate().take(k) {
        for (i, c) in atom.iter_mut().enumerate() {
            // As the setup transfer carries it.
            *c = f64::from(v[(i, a)] as f32);
        }
    }
    Ok((
        LearnedAtoms {
            tag,
            r: r as u8,
            k: k as u8,
            coef,
        },
        sv,
    ))
}

/// The bytes of an alphabet's setup transfer.
pub fn atoms_bytes(a: &LearnedAtoms) -> Vec<u8> {
    let mut buf = vec![0u8; LearnedAtoms::byte_len(usize::from(a.k))];
    let n = a.to_bytes(&mut buf).expect("sized above");
    buf.truncate(n);
    buf
}

/// Setup frames of an alphabet (transfer number = its tag).
pub fn atoms_frames(a: &LearnedAtoms) -> Result<Vec<mdlg_wire::FdFrame>, mdlg_wire::FrameError> {
    atoms_frames_with(a, 0)
}

/// [`atoms_frames`] with `trailer` bytes left at the end of each frame for
/// the secured mode (unsealed).
pub fn atoms_frames_with(
    a: &LearnedAtoms,
    trailer: usize,
) -> Result<Vec<mdlg_wire::FdFrame>, mdlg_wire::FrameError> {
    let mut out = Vec::new();
    mdlg_wire::setup::pack_setup_with(a.tag, SETUP_LEARNED_ATOMS, &atoms_bytes(a), trailer, |f| {
        out.push(f)
    })?;
    Ok(out)
}

/// Exact wire bits of frames.
fn wire_bits(frames: &[mdlg_wire::FdFrame]) -> u64 {
    mdlg_baselines::tally::FrameTally::of(frames).wire_bits_exact
}

/// Encodes with the atoms and without, and keeps the atoms only if the
/// segment frames plus the alphabet's setup frames take fewer wire bits
/// than the segment frames without them. Returns the encoding (its `atoms`
/// says which was kept).
pub fn encode_with_atoms(
    traj: &Trajectory,
    p: &EncoderParams,
    atoms: &LearnedAtoms,
) -> Result<Encoded, anyhow::Error> {
    let plain = encode(traj, &EncoderParams { atoms: None, ..*p })?;
    let with = encode(
        traj,
        &EncoderParams {
            atoms: Some(*atoms),
            ..*p
        },
    )?;
    let bits = |e: &Encoded| -> anyhow::Result<u64> {
        let mut f = Vec::new();
        mdlg_wire::msg::pack_stream(&e.start, &e.rows, |x| f.push(x))?;
        Ok(wire_bits(&f))
    };
    let setup = wire_bits(&atoms_frames(atoms)?);
    Ok(if bits(&with)? + setup < bits(&plain)? {
        with
    } else {
        plain
    })
}
