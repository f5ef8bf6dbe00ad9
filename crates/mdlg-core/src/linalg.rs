//! The small dense linear algebra the encoder and the law fit share: a
//! Cholesky factorisation of the leading `n × n` block of a fixed
//! `MAX_COEFS`-square array (the normal equations of a block fit), and the
//! two triangular solves that use it. Matrices are factored, never inverted.

use crate::poly::MAX_COEFS;

/// Solves `G x = h` for symmetric positive definite `G` (n ≤ MAX_COEFS) by
/// Cholesky factorisation in place. Returns false if `G` is not positive definite.
pub(crate) fn cholesky_solve(
    g: &mut [[f64; MAX_COEFS]; MAX_COEFS],
    h: &mut [f64; MAX_COEFS],
    n: usize,
) -> bool {
    if !cholesky(g, n) {
        return false;
    }
    cholesky_back(g, h, n);
    true
}

/// Cholesky factor `L` of the leading `n × n` block of `g` in place (the
/// lower triangle; only it is read). False if not positive definite (`g`
/// is then partly overwritten). A row at a time ([`factor_row`]).
pub(crate) fn cholesky(g: &mut [[f64; MAX_COEFS]; MAX_COEFS], n: usize) -> bool {
    for j in 0..n {
        let (done, rest) = g.split_at_mut(j);
        if !factor_row(&mut rest[0], done, j) {
            return false;
        }
    }
    true
}

/// Row `j` of a Cholesky factor: `row` holds row `j` of the matrix on entry
/// (the first `j + 1` entries are read) and the factor's row on exit, from
/// the factor's rows before it (`done`, at least `j` of them). Entry
/// `(j, c)` is `(g[j][c] − Σₖ₍<c₎ l[j][k]·l[c][k]) / l[c][c]`, the diagonal
/// `√(g[j][j] − Σₖ l[j][k]²)`, each sum in order of `k`; false where the
/// diagonal's radicand is not positive or under 10⁻¹⁴ of `g[j][j]` (not
/// positive definite, to working precision). [`cholesky`] and the
/// encoder's incrementally grown factor share it, so their factors are
/// the same bit for bit.
pub(crate) fn factor_row(row: &mut [f64; MAX_COEFS], done: &[[f64; MAX_COEFS]], j: usize) -> bool {
    for c in 0..j {
        let mut s = row[c];
        for k in 0..c {
            s -= row[k] * done[c][k];
        }
        row[c] = s / done[c][c];
    }
    let mut d = row[j];
    for k in 0..j {
        d -= row[k] * row[k];
    }
    if d <= row[j].abs() * 1e-14 || d <= 0.0 {
        return false;
    }
    row[j] = crate::math::sqrt(d);
    true
}

/// Solves `L Lᵀ x = h` in place with the factor of [`cholesky`].
pub(crate) fn cholesky_back(l: &[[f64; MAX_COEFS]; MAX_COEFS], h: &mut [f64; MAX_COEFS], n: usize) {
    for i in 0..n {
        let mut s = h[i];
        for k in 0..i {
            s -= l[i][k] * h[k];
        }
        h[i] = s / l[i][i];
    }
    for i in (0..n).rev() {
        let mut s = h[i];
        for k in i + 1..n {
            s -= l[k][i] * h[k];
        }
        h[i] = s / l[i][i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A symmetric positive definite `n × n` matrix (Hilbert plus the identity).
    fn spd(n: usize) -> [[f64; MAX_COEFS]; MAX_COEFS] {
        let mut g = [[0.0; MAX_COEFS]; MAX_COEFS];
        for (i, gi) in g.iter_mut().enumerate().take(n) {
            for (k, v) in gi.iter_mut().enumerate().take(n) {
                *v = 1.0 / (i + k + 1) as f64 + if i == k { 1.0 } else { 0.0 };
            }
        }
        g
    }

    #[test]
    fn solves_to_a_small_residual() {
        for n in 1..=MAX_COEFS {
            let g = spd(n);
            let x: [f64; MAX_COEFS] = core::array::from_fn(|i| (i as f64 - 2.5) * 0.75);
            let mut h = [0.0; MAX_COEFS];
            for i in 0..n {
                h[i] = (0..n).map(|k| g[i][k] * x[k]).sum();
            }
            let mut f = g;
            assert!(cholesky_solve(&mut f, &mut h, n));
            for i in 0..n {
                assert!(
                    (h[i] - x[i]).abs() < 1e-12,
                    "n {n}: x[{i}] = {} not {}",
                    h[i],
                    x[i]
                );
            }
        }
    }

    #[test]
    fn reads_only_the_lower_triangle() {
        let n = 5;
        let mut a = spd(n);
        let mut b = spd(n);
        for i in 0..n {
            for k in i + 1..n {
                b[i][k] = 1e6 * (i + k) as f64;
            }
        }
        assert!(cholesky(&mut a, n) && cholesky(&mut b, n));
        for i in 0..n {
            for k in 0..=i {
                assert_eq!(a[i][k], b[i][k]);
            }
        }
    }

    #[test]
    fn refuses_what_is_not_positive_definite() {
        let mut g = spd(4);
        g[3][3] = -1.0;
        assert!(!cholesky(&mut g, 4));
        // Rank-deficient: two equal rows and columns.
        let mut g = [[0.0; MAX_COEFS]; MAX_COEFS];
        for gi in g.iter_mut().take(3) {
            for v in gi.iter_mut().take(3) {
                *v = 1.0;
            }
        }
        assert!(!cholesky(&mut g, 3));
    }
}
