//! What every joint's fit over one interval shares ([`Design`]): the
//! samples' normalised times, their basis values (computed lazily, a few
//! columns at a time), the Gram matrix with the end-pull rows and its
//! Cholesky factor, so that a row search over six joints computes each
//! once.

use super::fit::Shape;
use crate::poly::{basis, bubble_weight, endpoint, Law, MAX_COEFS};
use alloc::vec::Vec;

/// Weight of the end-derivative pseudo-observations, relative to one sample
/// (before [`super::EncoderParams::end_pull_growth`]).
const END_PULL: f64 = 0.05;

/// `Σₛ x[s] · y[s]` in four interleaved partial sums (independent
/// additions pipeline, and the compiler vectorises them: one chain is
/// latency-bound), then the rest in order. `x` and `y` are as long.
#[inline(always)]
pub(super) fn dot4(x: &[f64], y: &[f64]) -> f64 {
    let mut a = [0.0f64; 4];
    let (xc, yc) = (x.chunks_exact(4), y.chunks_exact(4));
    let (xr, yr) = (xc.remainder(), yc.remainder());
    for (p, q) in xc.zip(yc) {
        a[0] += p[0] * q[0];
        a[1] += p[1] * q[1];
        a[2] += p[2] * q[2];
        a[3] += p[3] * q[3];
    }
    // Seen through, this sum leads the compiler to pair the lanes (0, 3)
    // and (1, 2) and to load every step of the loop above in halves;
    // behind `black_box` the loop loads whole pairs (the fast search
    // takes about 7 % fewer instructions). It steers code generation
    // only: the sums are the same either way.
    let a = core::hint::black_box(a);
    let mut r = (a[0] + a[1]) + (a[2] + a[3]);
    for (p, q) in xr.iter().zip(yr) {
        r += p * q;
    }
    r
}

/// Basis values column by column: term `i`'s values at the `m` samples
/// are `v[i·m .. (i + 1)·m]`, contiguous, so that the loops over samples
/// (Gram entries, right-hand sides, fitted values) vectorise.
#[derive(Clone, Copy)]
pub(super) struct Cols<'a> {
    pub v: &'a [f64],
    pub m: usize,
}

impl<'a> Cols<'a> {
    /// Term `i` at every sample.
    #[inline]
    pub fn col(&self, i: usize) -> &'a [f64] {
        &self.v[i * self.m..(i + 1) * self.m]
    }

    /// A sample at which the fit misses, if any, where
    /// `f[s] = Σᵢ c[i]·col(i)[s]` over `c`'s terms, summed in the order of
    /// `i` (as a per-sample `Iterator::sum` would: the same value bit for
    /// bit): a sample passes where `|f[s] − y[s]| ≤ within`, and elsewhere
    /// where `ok(s, f[s])` holds. The samples are taken a chunk at a time
    /// from the chunk that holds sample `from` to the end, then from the
    /// first, so that a caller who checks similar fits one after the other
    /// finds a miss where the last one was (the answer, whether one fails,
    /// does not depend on the order). The fitted values are formed a chunk
    /// at a time ([`Cols::fitted`]), and a chunk whose samples all lie
    /// within `within` is passed by one count over it, without a branch
    /// per sample.
    pub fn first_miss(
        &self,
        c: &[f64],
        from: usize,
        (y, within): (&[f64], f64),
        mut ok: impl FnMut(usize, f64) -> bool,
    ) -> Option<usize> {
        const CHUNK: usize = 64;
        let m = self.m;
        let first = if from < m { from / CHUNK * CHUNK } else { 0 };
        let mut buf = [0.0f64; CHUNK];
        let mut at = first;
        // False for NaN: such a sample is not plainly within.
        let plain = |fk: f64, yk: f64| crate::math::abs(fk - yk) <= within;
        for _ in 0..m.div_ceil(CHUNK) {
            let len = CHUNK.min(m - at);
            let f = &mut buf[..len];
            self.fitted(c, at, f);
            let yc = &y[at..at + len];
            let outside: usize = f
                .iter()
                .zip(yc)
                .map(|(&fk, &yk)| usize::from(!plain(fk, yk)))
                .sum();
            if outside > 0 {
                for (k, (&fk, &yk)) in f.iter().zip(yc).enumerate() {
                    if !plain(fk, yk) && !ok(at + k, fk) {
                        return Some(at + k);
                    }
                }
            }
            at += len;
            if at >= m {
                at = 0;
            }
        }
        None
    }
}

impl Cols<'_> {
    /// `f[k] = Σᵢ c[i]·col(i)[at + k]`, summed in the order of `i`, for
    /// the `f.len()` samples from `at`: [`LANES`] samples at a time with
    /// their partial sums held in registers through every term (one load
    /// per term and sample instead of a load, a store and a reload of the
    /// sum), the rest term by term; the same operations on every sample
    /// either way, so the same values bit for bit.
    #[inline]
    fn fitted(&self, c: &[f64], at: usize, f: &mut [f64]) {
        let m = self.m;
        let Some((&c0, rest)) = c.split_first() else {
            f.fill(0.0);
            return;
        };
        let whole = f.len() / LANES * LANES;
        let (head, tail) = f.split_at_mut(whole);
        for (blk, o) in head.chunks_exact_mut(LANES).enumerate() {
            let s = at + blk * LANES;
            let mut acc = [0.0f64; LANES];
            let b0 = &self.v[s..s + LANES];
            for (a, &b) in acc.iter_mut().zip(b0) {
                *a = c0 * b;
            }
            for (col, &ci) in self.v[m..].chunks_exact(m).zip(rest) {
                let b: &[f64; LANES] = col[s..s + LANES].try_into().expect("LANES values");
                for (a, &b) in acc.iter_mut().zip(b) {
                    *a += ci * b;
                }
            }
            o.copy_from_slice(&acc);
        }
        let at = at + whole;
        for (o, &b) in tail.iter_mut().zip(&self.col(0)[at..]) {
            *o = c0 * b;
        }
        for (i, &ci) in rest.iter().enumerate() {
            for (o, &b) in tail.iter_mut().zip(&self.col(i + 1)[at..]) {
                *o += ci * b;
            }
        }
    }
}

/// Samples whose fitted values [`Cols::fitted`] keeps in registers at once
/// (16 × f64: eight SSE2 registers).
const LANES: usize = 16;

/// Scratch buffers reused across fits.
#[derive(Default)]
pub(super) struct Scratch {
    pub y: Vec<f64>,
    pub abasis: Vec<[f64; MAX_COEFS]>,
    /// `abasis` column by column ([`Cols`]).
    pub acols: Vec<f64>,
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
    /// Basis values column by column ([`Cols`]): the first `cols` terms;
    /// empty until a joint needs them.
    basis: Vec<f64>,
    /// Terms computed so far.
    cols: usize,
    /// Per sample, the basis's variable `u(τ)`, the bubbles' weight,
    /// `2u − 1` and the last two Legendre values of the recurrence (the
    /// state after the last column computed).
    u: Vec<f64>,
    bw: Vec<f64>,
    x: Vec<f64>,
    p0: Vec<f64>,
    p1: Vec<f64>,
    /// The blocks' time warp `a` (the basis runs on `u(τ)`).
    warp: f64,
    /// Or the row's time law.
    law: Option<Law>,
    /// The Gram matrix's lower triangle, `have` rows accumulated (the rows
    /// after them hold an earlier design's values; above the diagonal, 0).
    pub g: [[f64; MAX_COEFS]; MAX_COEFS],
    have: usize,
    /// The Cholesky factor of the Gram matrix's leading block, `fac` rows
    /// of it, and whether each of them passed the factorisation's test
    /// ([`Design::factor`]).
    l: [[f64; MAX_COEFS]; MAX_COEFS],
    fac: usize,
    fac_ok: bool,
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
        emptied(&mut self.basis, m * nmax);
        for v in [
            &mut self.u,
            &mut self.bw,
            &mut self.x,
            &mut self.p0,
            &mut self.p1,
        ] {
            emptied(v, m);
        }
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
        // The Gram's rows are zeroed as they are grown ([`Design::grow`]),
        // not here: a design often needs a few of its 23.
        self.have = 0;
        self.fac = 0;
        self.fac_ok = true;
        self.w = w;
        self.pull = pull;
    }

    /// Samples its buffers have room for (the largest of them).
    pub fn rows_capacity(&self) -> usize {
        (self.basis.capacity() / MAX_COEFS)
            .max(self.tau.capacity())
            .max(self.u.capacity())
    }

    /// The basis values computed so far.
    #[inline]
    pub fn cols(&self) -> Cols<'_> {
        Cols {
            v: &self.basis,
            m: self.tau.len(),
        }
    }

    /// Makes the first `n` basis values of every sample available: at
    /// first at least [`FIRST_COLS`], later at least three more at a time
    /// (most blocks need few terms; the recurrence resumes where it
    /// stopped, so no value is computed twice). Column by column, each
    /// value by the operations of [`crate::poly::basis_values_from`] on
    /// its sample, so the values are its values bit for bit.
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
        let m = self.tau.len();
        // Each column appended in turn (no zero fill before it).
        if from == 0 {
            self.basis.clear();
            let (a, law) = (self.warp, self.law);
            // Each case decided once per column, not per sample (the
            // loops then specialise and vectorise; the same functions give
            // the same values).
            self.u.clear();
            match (&law, a == 0.0) {
                (Some(l), _) => self.u.extend(self.tau.iter().map(|&tau| l.at(tau).0)),
                (None, true) => self.u.extend_from_slice(&self.tau),
                (None, false) => self
                    .u
                    .extend(self.tau.iter().map(|&tau| crate::poly::warp(a, tau).0)),
            }
            for e in 0..(r + 1).min(cols) {
                let (u, out) = (self.u.iter(), &mut self.basis);
                match (r, e) {
                    (0, _) => out.extend(u.map(|&u| endpoint(0, 0, u).0)),
                    (1, 0) => out.extend(u.map(|&u| endpoint(1, 0, u).0)),
                    (1, 1) => out.extend(u.map(|&u| endpoint(1, 1, u).0)),
                    _ => out.extend(u.map(|&u| endpoint(r, e, u).0)),
                }
            }
            if cols > r + 1 {
                let u = &self.u;
                self.bw.clear();
                match r {
                    0 => self.bw.extend(u.iter().map(|&u| bubble_weight(0, u).0)),
                    1 => self.bw.extend(u.iter().map(|&u| bubble_weight(1, u).0)),
                    _ => self.bw.extend(u.iter().map(|&u| bubble_weight(r, u).0)),
                }
                self.x.clear();
                self.x.extend(u.iter().map(|&u| 2.0 * u - 1.0));
                self.p0.clear();
                self.p0.resize(m, 1.0);
                self.p1.clear();
                self.p1.extend_from_slice(&self.x);
            }
        }
        for k in from.max(r + 1)..cols {
            if k == r + 1 {
                self.basis.extend_from_slice(&self.bw);
            } else if k == r + 2 {
                let wx = self.bw.iter().zip(&self.x).map(|(&w, &x)| w * x);
                self.basis.extend(wx);
            } else {
                let (a, b) = crate::poly::LEGENDRE_AB[k - r - 2];
                let it = self
                    .bw
                    .iter()
                    .zip(&self.x)
                    .zip(self.p0.iter_mut().zip(self.p1.iter_mut()));
                self.basis.extend(it.map(|((&w, &x), (p0, p1))| {
                    let p2 = a * x * *p1 - b * *p0;
                    (*p0, *p1) = (*p1, p2);
                    w * p2
                }));
            }
        }
        debug_assert_eq!(self.basis.len(), m * cols);
        self.cols = cols;
    }

    /// The Cholesky factor of the first `n` rows of the Gram matrix
    /// (grown to at least `n`, [`Design::grow`]), or `None` where
    /// [`crate::linalg::cholesky`] would find that block not positive
    /// definite. Grown a row at a time and shared by every joint fitted
    /// over the design: the factor of a leading block is the leading block
    /// of the factor, and each row is computed by the routine `cholesky`
    /// runs ([`crate::linalg::factor_row`]), so the factor is `cholesky`'s
    /// bit for bit, without a copy of the matrix per solve.
    pub fn factor(&mut self, n: usize) -> Option<&[[f64; MAX_COEFS]; MAX_COEFS]> {
        debug_assert!(n <= self.have);
        while self.fac_ok && self.fac < n {
            let j = self.fac;
            let (done, rest) = self.l.split_at_mut(j);
            rest[0][..=j].copy_from_slice(&self.g[j][..=j]);
            if !crate::linalg::factor_row(&mut rest[0], done, j) {
                self.fac_ok = false;
                break;
            }
            self.fac += 1;
        }
        (self.fac >= n).then_some(&self.l)
    }

    /// Accumulates the Gram rows up to `n` terms.
    pub fn grow(&mut self, n: usize, r: usize) {
        while self.have < n {
            let i = self.have;
            let gi = &mut self.g[i];
            gi[..=i].fill(0.0);
            let b = Cols {
                v: &self.basis,
                m: self.tau.len(),
            };
            // One entry at a time, four partial sums.
            for (k, g) in gi.iter_mut().enumerate().take(i + 1) {
                *g += dot4(b.col(i), b.col(k));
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::poly::MAX_BUBBLES;

    /// Uneven sample times on an interval (a few outside it, as a law's
    /// or a jittered trajectory's may be).
    fn times() -> Vec<f64> {
        times_n(41)
    }

    fn times_n(n: usize) -> Vec<f64> {
        (0..n)
            .map(|k| 0.1 + k as f64 * 1e-3 + (k * k) as f64 * 3e-7)
            .collect()
    }

    /// A C1 design of samples `t` on `(0.1, dur)` with its first `cols`
    /// basis values.
    fn c1_design(t: &[f64], dur: f64, cols: usize) -> Design {
        let nmax = 2 + MAX_BUBBLES;
        let terms = Terms {
            r: 1,
            nmax,
            pull_growth: 1.0,
        };
        let mut d = Design::default();
        d.reset(t, (0.1, dur), terms, Shape::PLAIN);
        d.ensure_basis(1, cols, nmax);
        d
    }

    #[test]
    fn columns_are_the_per_sample_basis_values_bit_for_bit() {
        let law = Law {
            ta: 900,
            te: 1300,
            s0: 4000,
            s1: 0,
        };
        let shapes = [
            Shape::PLAIN,
            Shape { warp: 3, law: None },
            Shape {
                warp: -8,
                law: None,
            },
            Shape::law(law),
        ];
        let t = times();
        for r in 0..=2 {
            let nmax = r + 1 + MAX_BUBBLES;
            for shape in shapes {
                let mut d = Design::default();
                let terms = Terms {
                    r,
                    nmax,
                    pull_growth: 1.0,
                };
                d.reset(&t, (0.1, 0.042), terms, shape);
                // Grown in uneven steps, as fits ask for terms.
                for n in [r + 1, r + 2, 9, 10, 16, nmax] {
                    d.ensure_basis(r, n.min(nmax), nmax);
                    let cols = d.cols();
                    assert_eq!(cols.v.len(), d.cols * t.len());
                    for (s, &tau) in d.tau.iter().enumerate() {
                        let u = match (&shape.law, shape.warp_a()) {
                            (Some(l), _) => l.at(tau).0,
                            (None, 0.0) => tau,
                            (None, a) => crate::poly::warp(a, tau).0,
                        };
                        let mut row = [0.0; MAX_COEFS];
                        crate::poly::basis_values(r, u, &mut row[..d.cols]);
                        for (i, v) in row[..d.cols].iter().enumerate() {
                            assert_eq!(cols.col(i)[s].to_bits(), v.to_bits(), "r {r} term {i}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn the_shared_factor_is_choleskys_bit_for_bit() {
        let nmax = 2 + MAX_BUBBLES;
        // 60 samples: every block factors; 12: the high blocks are not
        // positive definite (more terms than samples), and both agree
        // where that starts.
        for m in [60, 12] {
            let mut d = c1_design(&times_n(m), 1e-3 * m as f64, nmax);
            d.grow(nmax, 1);
            let mut failed = false;
            for n in 1..=nmax {
                let mut g = d.g;
                let want = crate::linalg::cholesky(&mut g, n);
                let got = d.factor(n).copied();
                assert_eq!(got.is_some(), want, "m {m}, n {n}");
                failed |= !want;
                if let Some(l) = got {
                    for i in 0..n {
                        for k in 0..=i {
                            assert_eq!(
                                l[i][k].to_bits(),
                                g[i][k].to_bits(),
                                "m {m} n {n} ({i}, {k})"
                            );
                        }
                    }
                }
            }
            assert_eq!(failed, m == 12, "m {m}");
        }
    }

    #[test]
    fn samples_within_pass_and_the_others_go_to_the_callers_test() {
        // 300 samples (four full chunks and a short one), targets near the
        // fitted values, a few far off or NaN.
        let d = c1_design(&times_n(300), 0.35, 9);
        let cols = d.cols();
        let c: Vec<f64> = (0..9).map(|i| (i as f64 * 0.71).cos() * 1e-2).collect();
        let mut f = alloc::vec![0.0; 300];
        assert!(cols
            .first_miss(&c, 0, (&f.clone(), f64::NEG_INFINITY), |s, fs| {
                f[s] = fs;
                true
            })
            .is_none());
        let within = 1e-6;
        let (mut misses, mut runs) = (0, 0);
        for seed in 0..40u64 {
            let mut y: Vec<f64> = (0..300)
                .map(|s| {
                    f[s] + within
                        * (((s as u64 * 7919 + seed * 104_729) % 1000) as f64 / 500.0 - 1.0)
                })
                .collect();
            for k in 0..(seed % 4) {
                let s = ((seed * 37 + k * 101) % 300) as usize;
                y[s] = if k == 2 {
                    f64::NAN
                } else {
                    f[s] + 3.0 * within
                };
            }
            // The caller's test passes some of the samples beyond `within`.
            let ok = |s: usize, _: f64| (s + seed as usize) % 3 == 0;
            for from in [0, 63, 64, 200, 299, 1000] {
                let fast = cols.first_miss(&c, from, (&y, within), ok);
                let each = cols.first_miss(&c, from, (&y, f64::NEG_INFINITY), |s, fs| {
                    crate::math::abs(fs - y[s]) <= within || ok(s, fs)
                });
                assert_eq!(fast, each, "seed {seed} from {from}");
                misses += usize::from(fast.is_some());
                runs += 1;
            }
        }
        assert!(misses > 0 && misses < runs, "{misses} misses in {runs}");
    }

    #[test]
    fn fitted_values_and_dots_sum_in_the_per_sample_order() {
        // Four chunks of fitted values, the last one short.
        let t = times_n(200);
        let nmax = 2 + MAX_BUBBLES;
        let d = c1_design(&t, 0.042, nmax);
        let cols = d.cols();
        let zeros = alloc::vec![0.0; t.len()];
        let none = (&zeros[..], f64::NEG_INFINITY);
        let c: Vec<f64> = (0..nmax).map(|i| (i as f64 * 0.37).sin() * 1e-3).collect();
        let mut seen = 0;
        assert!(cols
            .first_miss(&c, 0, none, |s, fs| {
                let each: f64 = (0..nmax).map(|i| c[i] * cols.col(i)[s]).sum();
                assert_eq!((s, fs.to_bits()), (seen, each.to_bits()));
                seen += 1;
                true
            })
            .is_none());
        assert_eq!(seen, t.len());
        // It stops at the first sample that fails.
        let mut calls = 0;
        let miss = cols.first_miss(&c, 0, none, |s, _| {
            calls += 1;
            s < 20
        });
        assert_eq!(miss, Some(20));
        assert_eq!(calls, 21);
        // From a later chunk on: that chunk first, then around; every
        // sample once when none fails.
        let mut order = Vec::new();
        assert_eq!(
            cols.first_miss(&c, 0, none, |s, _| {
                order.push(s);
                true
            }),
            None
        );
        let want: Vec<usize> = (0..200).collect();
        assert_eq!(order, want);
        order.clear();
        assert_eq!(
            cols.first_miss(&c, 150, none, |s, _| {
                order.push(s);
                true
            }),
            None
        );
        let want: Vec<usize> = (128..200).chain(0..128).collect();
        assert_eq!(order, want);
        // The first miss from the hint's chunk on, wrapping around.
        assert_eq!(
            cols.first_miss(&c, 70, none, |s, _| s != 17 && s != 190),
            Some(190)
        );
        assert_eq!(cols.first_miss(&c, 199, none, |s, _| s != 17), Some(17));
        assert_eq!(cols.first_miss(&c, 500, none, |s, _| s != 17), Some(17));
        // Four partial sums by sample index mod 4, then the rest in order.
        let (x, y) = (cols.col(3), cols.col(5));
        let m4 = x.len() / 4 * 4;
        let mut a = [0.0f64; 4];
        for s in 0..m4 {
            a[s % 4] += x[s] * y[s];
        }
        let mut want = (a[0] + a[1]) + (a[2] + a[3]);
        for s in m4..x.len() {
            want += x[s] * y[s];
        }
        assert_eq!(dot4(x, y).to_bits(), want.to_bits());
    }
}
