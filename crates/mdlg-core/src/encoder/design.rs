//! What every joint's fit over one interval shares ([`Design`]): the
//! samples' normalised times, their basis values (computed lazily, a few
//! columns at a time) and the Gram matrix with the end-pull rows, so that a
//! row search over six joints computes each once.

use super::fit::Shape;
use crate::poly::{basis, Law, MAX_COEFS};
use alloc::vec::Vec;

/// Weight of the end-derivative pseudo-observations, relative to one sample
/// (before [`super::EncoderParams::end_pull_growth`]).
const END_PULL: f64 = 0.05;

/// `Σₛ basis[s][i] · f(basis[s], s)` over the samples, in four interleaved
/// partial sums.
#[inline(always)]
pub(super) fn dot4(
    basis: &[[f64; MAX_COEFS]],
    i: usize,
    f: impl Fn(&[f64; MAX_COEFS], usize) -> f64,
) -> f64 {
    let mut a = [0.0f64; 4];
    let mut chunks = basis.chunks_exact(4);
    let mut s = 0usize;
    for c in &mut chunks {
        a[0] += c[0][i] * f(&c[0], s);
        a[1] += c[1][i] * f(&c[1], s + 1);
        a[2] += c[2][i] * f(&c[2], s + 2);
        a[3] += c[3][i] * f(&c[3], s + 3);
        s += 4;
    }
    let mut r = (a[0] + a[1]) + (a[2] + a[3]);
    for (o, b) in chunks.remainder().iter().enumerate() {
        r += b[i] * f(b, s + o);
    }
    r
}

/// Scratch buffers reused across fits.
#[derive(Default)]
pub(super) struct Scratch {
    pub y: Vec<f64>,
    pub abasis: Vec<[f64; MAX_COEFS]>,
}

/// What every joint's fit over one interval shares: the samples'
/// normalised times, their basis values and the Gram matrix of the
/// least-squares fit (with the end-pull rows), grown one term at a time.
/// Joints fitted over the same interval in one row search use one design,
/// so each is computed once instead of once per joint; every entry is
/// computed exactly as a fresh per-joint accumulation would, so the blocks
/// chosen are the same bit for bit.
#[derive(Default)]
pub(super) struct Design {
    pub tau: Vec<f64>,
    /// The same samples' τ as a joint computes it
    /// ([`crate::poly32::tau`]): what the check evaluates at.
    pub tau32: Vec<f32>,
    /// Basis values per sample (`nmax` terms); empty until a joint needs them.
    pub basis: Vec<[f64; MAX_COEFS]>,
    /// Basis values computed per sample (the leading columns of `basis`).
    cols: usize,
    /// Per sample, the recurrence state after the last column computed.
    leg: Vec<[f64; 4]>,
    /// The blocks' time warp `a` (the basis runs on `u(τ)`).
    warp: f64,
    /// Or the row's time law.
    law: Option<Law>,
    /// The Gram matrix's lower triangle, `have` rows accumulated.
    pub g: [[f64; MAX_COEFS]; MAX_COEFS],
    have: usize,
    /// Weight of the end-pull rows and the rows themselves.
    pub w: f64,
    pub pull: [[f64; MAX_COEFS]; 2],
}

impl Design {
    /// Makes this the design of samples at times `t` on `(t0, dur)`,
    /// keeping the buffers' capacity.
    pub fn reset(&mut self, t: &[f64], (t0, dur): (f64, f64), terms: Terms, shape: Shape) {
        let Terms {
            r,
            nmax,
            pull_growth,
        } = terms;
        let (warp, law) = (shape.warp_a(), shape.law);
        self.warp = warp;
        self.law = law;
        let m = t.len();
        emptied(&mut self.tau, m);
        self.tau.extend(t.iter().map(|&x| (x - t0) / dur));
        let d32 = dur as f32;
        emptied(&mut self.tau32, m);
        self.tau32
            .extend(t.iter().map(|&x| crate::poly32::tau(x - t0, d32)));
        emptied(&mut self.basis, m);
        emptied(&mut self.leg, m);
        self.cols = 0;
        // No pull under a time law: the end velocity is the path slope
        // times the law's end speed, which may be nearly 0 (a move that
        // brakes), and pulling it would distort the whole fit.
        let w = if law.is_some() {
            0.0
        } else {
            END_PULL * (pull_growth * crate::math::sqrt(m as f64)).max(1.0)
        };
        let mut pull = [[0.0; MAX_COEFS]; 2];
        // τ-derivatives at τ = 1 of each basis function of u(τ).
        let (_, du, ddu) = match &law {
            Some(l) => l.at(1.0),
            None => crate::poly::warp(warp, 1.0),
        };
        for (d, prow) in pull.iter_mut().enumerate().take(r) {
            for (i, v) in prow.iter_mut().enumerate().take(nmax) {
                let (_, b1, b2) = basis(r, i, 1.0);
                let (d1, d2) = if warp == 0.0 && law.is_none() {
                    (b1, b2)
                } else {
                    (b1 * du, b2 * du * du + b1 * ddu)
                };
                *v = w * if d == 0 { d1 } else { d2 };
            }
        }
        self.g = [[0.0; MAX_COEFS]; MAX_COEFS];
        self.have = 0;
        self.w = w;
        self.pull = pull;
    }

    /// Samples its buffers have room for (the largest of them).
    pub fn rows_capacity(&self) -> usize {
        self.basis
            .capacity()
            .max(self.tau.capacity())
            .max(self.leg.capacity())
    }

    /// Makes the first `n` basis values of every sample available: at
    /// first at least [`FIRST_COLS`], later at least three more at a time
    /// (most blocks need few terms; the recurrence resumes where it
    /// stopped, so no value is computed twice).
    pub fn ensure_basis(&mut self, r: usize, n: usize, nmax: usize) {
        if self.cols >= n {
            return;
        }
        let cols = if self.cols == 0 {
            n.max(FIRST_COLS)
        } else {
            n.max(self.cols + 3)
        }
        .min(nmax);
        let from = self.cols;
        self.basis.resize(self.tau.len(), [0.0; MAX_COEFS]);
        self.leg.resize(self.tau.len(), [0.0; 4]);
        let (a, law) = (self.warp, self.law);
        for ((row, st), &tau) in self.basis.iter_mut().zip(&mut self.leg).zip(&self.tau) {
            let u = match &law {
                Some(l) => l.at(tau).0,
                None if a == 0.0 => tau,
                None => crate::poly::warp(a, tau).0,
            };
            crate::poly::basis_values_from(r, u, &mut row[..cols], from, st);
        }
        self.cols = cols;
    }

    /// Accumulates the Gram rows up to `n` terms.
    pub fn grow(&mut self, n: usize, r: usize) {
        while self.have < n {
            let i = self.have;
            let gi = &mut self.g[i];
            // One entry at a time, four partial sums (independent
            // additions pipeline; one chain is latency-bound).
            for (k, g) in gi.iter_mut().enumerate().take(i + 1) {
                *g += dot4(&self.basis, i, |b, _| b[k]);
            }
            for prow in self.pull.iter().take(r) {
                for k in 0..=i {
                    gi[k] += prow[i] * prow[k];
                }
            }
            self.have += 1;
        }
    }
}

/// Empties `v` with room for `m` items: a buffer too small is replaced,
/// not grown (growing an empty buffer reallocates, and the allocator copies
/// all of its old contents; that copying was a tenth of the full search's
/// instructions).
fn emptied<T>(v: &mut Vec<T>, m: usize) {
    if v.capacity() < m {
        *v = Vec::with_capacity(m);
    } else {
        v.clear();
    }
}

/// Basis values a design computes first (C1: the end-point terms and four
/// bubbles). Measured by instruction counts (callgrind) of the fast search
/// on a generated 20 s `ptp` trajectory: 4, 6, 8 and all are within 10 %.
const FIRST_COLS: usize = 6;

/// Designs kept per row search before the cache is emptied (rows of basis
/// values: about 8 MB).
pub(super) const DESIGN_ROWS: usize = 1 << 16;

/// The terms a design is built for: continuity order `r`, at most `nmax`
/// terms, and the end pull's growth with the number of samples
/// ([`super::EncoderParams::end_pull_growth`]).
#[derive(Clone, Copy)]
pub(super) struct Terms {
    pub r: usize,
    pub nmax: usize,
    pub pull_growth: f64,
}
