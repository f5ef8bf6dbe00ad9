//! The MDLg generator and parser exactly as the paper publishes them
//! (Table 1 and section 4), kept as the baseline every other method is
//! measured against.
//!
//! Per joint: segment at transition points of |ü| (section 4.1), stretch every
//! segment to the common length `L = max(m, k)` (eqs. 10–11), project it on
//! the alphabet with trapezoidal inner products (eqs. 13, 14, 17), and, while
//! the residual energy `‖u_s‖² − αᵀGα` is at least ε, add the orthogonal
//! residual as a new atom (eq. 16) and project again.
//!
//! Where this code departs from the text, and why:
//! - α solves `Gα = v` without forming or inverting `G`: the weighted atom
//!   matrix `W^½U` (W the trapezoid weights of eq. 17) is factored as `QR`,
//!   so `G = RᵀR` and `α = R⁻¹QᵀW^½u_s`. With the default alphabet `G` has a
//!   condition number near 6e9; the QR route loses √cond(G) instead of cond(G)
//!   digits. The condition number is reported ([`PaperJoint::gram_condition`]).
//! - A grown atom is the residual `u⊥` scaled to unit norm. A scaled copy spans
//!   the same space, so coefficients and reconstruction are unchanged in exact
//!   arithmetic; the scaling keeps `G` from mixing entries of 1 and 1e-12.
//! - Each joint holds its own alphabet (each joint controller stores Σ); the
//!   segmentation threshold (rad/s²) and the energy threshold (rad²·s) are two
//!   parameters, since the paper's single ε has two different units.
//! - The published code fitted its initial atoms to each joint's whole signal
//!   (Table 1, line 1) so that the alphabet already carried the trajectory;
//!   this code follows the text (section 4.2): a fixed initial alphabet of
//!   analytic atoms ([`BasisFn::PAPER_INITIAL`] by default), so that every
//!   waveform the joint must also hold is a grown atom, and counted.

use crate::alphabet::{eval_merged, Atom, BasisFn};
use crate::segment::{stretch, transition_boundaries};
use crate::trajectory::Trajectory;
use alloc::vec::Vec;
use nalgebra::{DMatrix, DVector};

/// Parameters of the published method.
#[derive(Debug, Clone, PartialEq)]
pub struct PaperParams {
    /// Segmentation threshold ε on |ü| [rad/s²]. Default 0.05.
    pub eps_accel: f64,
    /// Residual-energy threshold ε of eq. (16) [rad²·s]. Default 1e-9.
    pub eps_energy: f64,
    /// The initial alphabet Σ_init. Default [`BasisFn::PAPER_INITIAL`].
    pub initial: Vec<BasisFn>,
    /// Sample length `k` of the alphabet's waveforms; the common segment
    /// length is `L = max(m, k)`. Default 0 (so `L = m`).
    pub atom_len: usize,
}

impl Default for PaperParams {
    fn default() -> Self {
        Self {
            eps_accel: 0.05,
            eps_energy: 1e-9,
            initial: BasisFn::PAPER_INITIAL.to_vec(),
            atom_len: 0,
        }
    }
}

/// Why the published method could not encode a trajectory.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PaperError {
    /// The Gram matrix of this joint's alphabet is not positive definite
    /// (linearly dependent atoms on the sample grid).
    #[error("joint {joint}: Gram matrix of {atoms} atoms is not positive definite")]
    SingularGram {
        /// Joint index, from 0.
        joint: usize,
        /// Atoms in the alphabet at that point.
        atoms: usize,
    },
    /// A parameter is out of range.
    #[error("parameter `{name}` must be finite and positive")]
    BadParameter {
        /// Its name.
        name: &'static str,
    },
}

/// An atom of a grown alphabet, owned (host side).
#[derive(Debug, Clone, PartialEq)]
pub enum AtomData {
    /// Closed form, known to the joint in advance.
    Analytic(BasisFn),
    /// A grown waveform of `L` samples that must reach the joint before motion.
    Sampled(Vec<f64>),
}

impl AtomData {
    /// The borrowed form the joint-side evaluator takes.
    pub fn as_atom(&self) -> Atom<'_> {
        match self {
            AtomData::Analytic(f) => Atom::Analytic(*f),
            AtomData::Sampled(s) => Atom::Sampled(s),
        }
    }
}

/// One coefficient tuple ρ̃ = (α₁ … αₙ, β).
#[derive(Debug, Clone, PartialEq)]
pub struct PaperSegment {
    /// First sample of the segment.
    pub start: usize,
    /// Last sample of the segment (the next segment's first).
    pub end: usize,
    /// Coefficients on the atoms that existed when the segment was coded.
    pub alpha: Vec<f64>,
    /// Duration scale: this segment lasts `β · T_s`.
    pub beta: f64,
}

/// One joint's alphabet and MDLg string.
#[derive(Debug, Clone, PartialEq)]
pub struct PaperJoint {
    /// Σ after growth: the initial atoms, then the grown ones.
    pub alphabet: Vec<AtomData>,
    /// The MDLg string.
    pub segments: Vec<PaperSegment>,
    /// Common stretched length `L` \[samples\].
    pub len: usize,
    /// Common stretched duration `T_s = (L − 1)·Δt` \[s\], with Δt the mean
    /// sample interval.
    pub t_s: f64,
    /// Largest 2-norm condition number of `G` met while coding this joint.
    pub gram_condition: f64,
}

/// The published method's output for a whole trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct PaperEncoding {
    /// Start time of the trajectory \[s\].
    pub t0: f64,
    /// One entry per joint.
    pub joints: Vec<PaperJoint>,
}

/// The three cost counts of issue #2, over a set of joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PaperCost {
    /// Segments (coefficient tuples).
    pub segments: usize,
    /// The paper's count: coefficients α sent in real time.
    pub coefficients: usize,
    /// Coefficients plus one β per segment.
    pub coefficients_and_beta: usize,
    /// Atoms in the alphabets (initial + grown).
    pub atoms: usize,
    /// Grown atoms: sampled waveforms the joint must receive before motion.
    pub grown_atoms: usize,
    /// Samples in the grown atoms (each `L` long).
    pub grown_samples: usize,
    /// Samples of the whole alphabet stored as waveforms, as the paper's parser
    /// holds `Σ_s ∈ R^{j×L}` (initial atoms included).
    pub alphabet_samples: usize,
}

/// Trapezoidal inner product of eq. (17) on a uniform grid of step `dt`.
fn trap(a: &[f64], b: &[f64], dt: f64) -> f64 {
    let n = a.len();
    let mut s = 0.0;
    for i in 0..n - 1 {
        s += a[i] * b[i] + a[i + 1] * b[i + 1];
    }
    0.5 * dt * s
}

fn grid_samples(f: BasisFn, len: usize) -> Vec<f64> {
    (0..len)
        .map(|i| f.eval(i as f64 / (len - 1) as f64))
        .collect()
}

/// Square roots of the trapezoid weights of eq. (17) on `len` points of step `dt`.
fn sqrt_weights(len: usize, dt: f64) -> DVector<f64> {
    DVector::from_fn(len, |i, _| {
        let w = if i == 0 || i == len - 1 { 0.5 * dt } else { dt };
        crate::math::sqrt(w)
    })
}

/// The factored projection for one alphabet: `W^½U = QR`, so that
/// `G = UᵀWU = RᵀR` and `Gα = v` becomes `Rα = Qᵀ W^½ u_s`, which needs only
/// √cond(G) of the working precision instead of cond(G).
struct Projector {
    qr: nalgebra::linalg::QR<f64, nalgebra::Dyn, nalgebra::Dyn>,
    /// 2-norm condition number of G.
    cond: f64,
}

impl Projector {
    fn new(waves: &[Vec<f64>], sw: &DVector<f64>, joint: usize) -> Result<Self, PaperError> {
        let (len, n) = (sw.len(), waves.len());
        if len < n {
            // Fewer grid points than atoms: G = UᵀWU has rank ≤ len < n.
            return Err(PaperError::SingularGram { joint, atoms: n });
        }
        let a = DMatrix::from_fn(len, n, |r, c| sw[r] * waves[c][r]);
        let sv = a.clone().singular_values();
        let (lo, hi) = sv.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &s| {
            (lo.min(s), hi.max(s))
        });
        if lo.is_nan() || lo <= hi * 1e-15 {
            return Err(PaperError::SingularGram { joint, atoms: n });
        }
        let cond = (hi / lo) * (hi / lo);
        Ok(Self { qr: a.qr(), cond })
    }

    /// α for the stretched segment `us`.
    fn solve(
        &self,
        us: &[f64],
        sw: &DVector<f64>,
        joint: usize,
    ) -> Result<DVector<f64>, PaperError> {
        let n = self.qr.r().ncols();
        let mut b = DVector::from_fn(us.len(), |i, _| sw[i] * us[i]);
        self.qr.q_tr_mul(&mut b);
        let rhs = b.rows(0, n).into_owned();
        self.qr
            .r()
            .solve_upper_triangular(&rhs)
            .ok_or(PaperError::SingularGram { joint, atoms: n })
    }
}

/// Runs the generator of Table 1 on every joint of `traj`.
pub fn encode(traj: &Trajectory, p: &PaperParams) -> Result<PaperEncoding, PaperError> {
    for (name, v) in [("eps_accel", p.eps_accel), ("eps_energy", p.eps_energy)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(PaperError::BadParameter { name });
        }
    }
    let t = traj.times();
    let dt = traj.mean_dt();
    let mut joints = Vec::with_capacity(traj.joints());
    for j in 0..traj.joints() {
        let u = traj.joint(j);
        let b = transition_boundaries(t, u, p.eps_accel);
        let m = b.windows(2).map(|w| w[1] - w[0] + 1).max().unwrap_or(2);
        let len = m.max(p.atom_len).max(2);
        let t_s = (len - 1) as f64 * dt;

        let sw = sqrt_weights(len, dt);
        let mut alphabet: Vec<AtomData> =
            p.initial.iter().map(|&f| AtomData::Analytic(f)).collect();
        let mut waves: Vec<Vec<f64>> = p.initial.iter().map(|&f| grid_samples(f, len)).collect();
        let mut proj = Projector::new(&waves, &sw, j)?;
        let mut cond = proj.cond;
        let mut segments = Vec::with_capacity(b.len() - 1);
        for w in b.windows(2) {
            let (s0, s1) = (w[0], w[1]);
            let us = stretch(&t[s0..=s1], &u[s0..=s1], len);
            let mut grown_here = 0;
            let alpha = loop {
                let alpha = proj.solve(&us, &sw, j)?;
                // ‖u_s‖² − αᵀGα, computed as the energy of the residual itself
                // (the same quantity in exact arithmetic, without cancellation).
                let mut r = us.clone();
                for (a, wv) in alpha.iter().zip(&waves) {
                    for (ri, wi) in r.iter_mut().zip(wv) {
                        *ri -= a * wi;
                    }
                }
                let residual_energy = trap(&r, &r, dt);
                // One grown atom makes the residual vanish in exact arithmetic;
                // a second try only absorbs rounding. Stop there.
                if residual_energy < p.eps_energy || grown_here == 2 {
                    break alpha;
                }
                let norm = crate::math::sqrt(residual_energy);
                r.iter_mut().for_each(|x| *x /= norm);
                waves.push(r.clone());
                alphabet.push(AtomData::Sampled(r));
                proj = Projector::new(&waves, &sw, j)?;
                cond = cond.max(proj.cond);
                grown_here += 1;
            };
            segments.push(PaperSegment {
                start: s0,
                end: s1,
                alpha: alpha.iter().copied().collect(),
                // Eq. (11): T_i / T_s, which is (s − 1)/(L − 1) on uniform sampling.
                beta: (t[s1] - t[s0]) / t_s,
            });
        }
        joints.push(PaperJoint {
            alphabet,
            segments,
            len,
            t_s,
            gram_condition: cond,
        });
    }
    Ok(PaperEncoding { t0: t[0], joints })
}

impl PaperJoint {
    /// The parser of section 4.3: the joint's reference at time `t` \[s\],
    /// rebuilt from the alphabet, the α rows and the β values alone (segment
    /// start times are accumulated from `β · T_s`). Before the first segment
    /// and after the last, the nearest segment end is held.
    pub fn eval(&self, t0: f64, t: f64) -> f64 {
        let atoms: Vec<Atom<'_>> = self.alphabet.iter().map(AtomData::as_atom).collect();
        self.eval_with(&atoms, t0, t)
    }

    fn eval_with(&self, atoms: &[Atom<'_>], t0: f64, t: f64) -> f64 {
        let mut start = t0;
        let last = self.segments.len() - 1;
        for (i, s) in self.segments.iter().enumerate() {
            let dur = s.beta * self.t_s;
            if t < start + dur || i == last {
                let tau = ((t - start) / dur).clamp(0.0, 1.0);
                return eval_merged(atoms, &s.alpha, tau);
            }
            start += dur;
        }
        0.0
    }

    /// The reference at each of `times` (one pass; times need not be sorted).
    pub fn eval_many(&self, t0: f64, times: &[f64]) -> Vec<f64> {
        let atoms: Vec<Atom<'_>> = self.alphabet.iter().map(AtomData::as_atom).collect();
        times
            .iter()
            .map(|&t| self.eval_with(&atoms, t0, t))
            .collect()
    }

    /// This joint's cost counts.
    pub fn cost(&self) -> PaperCost {
        let coefficients: usize = self.segments.iter().map(|s| s.alpha.len()).sum();
        let grown = self
            .alphabet
            .iter()
            .filter(|a| matches!(a, AtomData::Sampled(_)))
            .count();
        PaperCost {
            segments: self.segments.len(),
            coefficients,
            coefficients_and_beta: coefficients + self.segments.len(),
            atoms: self.alphabet.len(),
            grown_atoms: grown,
            grown_samples: grown * self.len,
            alphabet_samples: self.alphabet.len() * self.len,
        }
    }
}

impl core::ops::Add for PaperCost {
    type Output = PaperCost;
    fn add(self, o: PaperCost) -> PaperCost {
        PaperCost {
            segments: self.segments + o.segments,
            coefficients: self.coefficients + o.coefficients,
            coefficients_and_beta: self.coefficients_and_beta + o.coefficients_and_beta,
            atoms: self.atoms + o.atoms,
            grown_atoms: self.grown_atoms + o.grown_atoms,
            grown_samples: self.grown_samples + o.grown_samples,
            alphabet_samples: self.alphabet_samples + o.alphabet_samples,
        }
    }
}

impl PaperEncoding {
    /// Rebuilds every joint at `times` \[s\]: `out[j][k]`.
    pub fn reconstruct(&self, times: &[f64]) -> Vec<Vec<f64>> {
        self.joints
            .iter()
            .map(|j| j.eval_many(self.t0, times))
            .collect()
    }

    /// Cost counts summed over the joints for which `include(j)` holds.
    pub fn cost_of(&self, include: impl Fn(usize) -> bool) -> PaperCost {
        self.joints
            .iter()
            .enumerate()
            .filter(|(j, _)| include(*j))
            .fold(PaperCost::default(), |acc, (_, pj)| acc + pj.cost())
    }
}
