//! Time-domain segmentation (paper, section 4.1) and time scaling (eqs. 10–11).
//!
//! A *transition point* is a sample `k` where the magnitude of the discrete
//! second derivative crosses the threshold ε between `k − 1` and `k`, in
//! either direction. (Eq. 8 as printed repeats the first difference; the
//! second difference is meant.) With non-uniform sampling the three-point
//! second derivative on unequal steps is used; on uniform steps it is the
//! textbook `(u₊ − 2u + u₋)/Δt²`.

use alloc::vec::Vec;

/// Discrete second derivative at interior samples `1..n−1` [unit/s²];
/// index `i` of the result is sample `i + 1`.
pub fn second_difference(t: &[f64], u: &[f64]) -> Vec<f64> {
    (1..u.len().saturating_sub(1))
        .map(|k| {
            let h0 = t[k] - t[k - 1];
            let h1 = t[k + 1] - t[k];
            2.0 * ((u[k + 1] - u[k]) / h1 - (u[k] - u[k - 1]) / h0) / (h0 + h1)
        })
        .collect()
}

/// Segment boundaries of one signal: sample indices `0 = b₀ < b₁ < … < bₘ = n − 1`.
/// Segment `i` covers samples `bᵢ ..= bᵢ₊₁` (neighbours share their boundary
/// sample, so segment durations add up to the signal's).
pub fn transition_boundaries(t: &[f64], u: &[f64], eps: f64) -> Vec<usize> {
    let n = u.len();
    let acc = second_difference(t, u);
    let mut b = Vec::with_capacity(8);
    b.push(0);
    for i in 1..acc.len() {
        let (prev, cur) = (crate::math::abs(acc[i - 1]), crate::math::abs(acc[i]));
        let crossed = (prev > eps && cur < eps) || (prev < eps && cur > eps);
        let k = i + 1; // sample index of acc[i]
        if crossed && k > *b.last().unwrap_or(&0) && k < n - 1 {
            b.push(k);
        }
    }
    b.push(n - 1);
    b
}

/// Eq. (10)–(11): a segment of `s` samples stretched to `len` samples has
/// `β_s = (len − 1)/(s − 1)`; the transmitted β is its inverse,
/// `β = (s − 1)/(len − 1)` (for uniform sampling: the segment's duration over
/// the common duration `T_s`).
pub fn beta(s: usize, len: usize) -> f64 {
    (s - 1) as f64 / (len - 1) as f64
}

/// Resamples the segment `(t, u)` onto `len` points uniform in normalised time
/// (linear interpolation between the original samples): the stretched
/// segment `u_s` of the paper. `len ≥ 2`, `t` strictly increasing.
pub fn stretch(t: &[f64], u: &[f64], len: usize) -> Vec<f64> {
    let t0 = t[0];
    let span = t[t.len() - 1] - t0;
    let mut out = Vec::with_capacity(len);
    let mut k = 0;
    for i in 0..len {
        let x = t0 + span * i as f64 / (len - 1) as f64;
        while k + 2 < t.len() && t[k + 1] < x {
            k += 1;
        }
        let f = ((x - t[k]) / (t[k + 1] - t[k])).clamp(0.0, 1.0);
        out.push(u[k] + f * (u[k + 1] - u[k]));
    }
    out
}
