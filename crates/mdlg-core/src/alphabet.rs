//! Motion atoms as a joint holds them, and the evaluation of a merged atom
//! `Σ αⱼ uⱼ(τ)` on normalised time τ ∈ [0, 1].
//!
//! This is the joint-side half of the method: it allocates nothing, needs no
//! `std`, and is what a drive runs every servo tick. Time scaling (β in the
//! paper) is the caller's: a segment of duration `T` evaluated at local time
//! `t` uses `τ = t / T`.

use crate::math;
use core::f64::consts::PI;

/// An analytic atom on normalised time τ ∈ [0, 1]. The joint evaluates it in
/// closed form, so it costs nothing to transmit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BasisFn {
    /// `τᵖ`.
    Monomial(u8),
    /// `sin(k·π·τ)`.
    Sin(u8),
    /// `cos(k·π·τ)`.
    Cos(u8),
}

impl BasisFn {
    /// Value at normalised time `tau`.
    #[inline]
    pub fn eval(self, tau: f64) -> f64 {
        match self {
            BasisFn::Monomial(p) => math::powi(tau, u32::from(p)),
            BasisFn::Sin(k) => math::sin(f64::from(k) * PI * tau),
            BasisFn::Cos(k) => math::cos(f64::from(k) * PI * tau),
        }
    }

    /// The paper's initial alphabet Σ_init, as this crate reads section 4.2:
    /// the quadratic, cubic and quintic spline shapes of eq. (3) together with
    /// the constant and linear terms those splines carry (`1, τ, τ², τ³, τ⁵`),
    /// a sine half-wave `sin(πτ)`, and the first full Fourier pair
    /// `sin(2πτ), cos(2πτ)`. Eight atoms.
    pub const PAPER_INITIAL: [BasisFn; 8] = [
        BasisFn::Monomial(0),
        BasisFn::Monomial(1),
        BasisFn::Monomial(2),
        BasisFn::Monomial(3),
        BasisFn::Monomial(5),
        BasisFn::Sin(1),
        BasisFn::Sin(2),
        BasisFn::Cos(2),
    ];
}

/// An atom held by the joint: analytic, or a waveform sampled at uniform
/// steps of τ (the residual atoms the paper's generator grows).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Atom<'a> {
    /// Closed form.
    Analytic(BasisFn),
    /// Samples at `τ = i / (n − 1)`, `n ≥ 2`; linear interpolation between
    /// them. A slice of fewer than 2 samples evaluates to its only value, or 0.
    Sampled(&'a [f64]),
}

impl Atom<'_> {
    /// Value at normalised time `tau`, clamped to [0, 1].
    #[inline]
    pub fn eval(&self, tau: f64) -> f64 {
        match *self {
            Atom::Analytic(f) => f.eval(tau),
            Atom::Sampled(s) => sample_lerp(s, tau),
        }
    }
}

/// Linear interpolation of samples on a uniform grid over [0, 1].
#[inline]
pub fn sample_lerp(s: &[f64], tau: f64) -> f64 {
    match s.len() {
        0 => 0.0,
        1 => s[0],
        n => {
            let x = tau.clamp(0.0, 1.0) * (n - 1) as f64;
            let i = (math::floor(x) as usize).min(n - 2);
            let f = x - i as f64;
            s[i] + f * (s[i + 1] - s[i])
        }
    }
}

/// `Σ αⱼ uⱼ(τ)`: the merged atom of eq. (7) at normalised time `tau`. Atoms
/// beyond `alpha.len()` count with coefficient 0 (the paper's rows of A that
/// predate later atoms).
#[inline]
pub fn eval_merged(atoms: &[Atom<'_>], alpha: &[f64], tau: f64) -> f64 {
    atoms.iter().zip(alpha).map(|(u, a)| a * u.eval(tau)).sum()
}
