//! Finding a row's shared time law ([`Law`]) from the joints' samples.
//!
//! Every joint of one planned move is a smooth function of the path
//! parameter: `q_j(t) = P_j(u(t))`. For a trial law the best `P_j` of a given
//! degree is a linear least-squares fit, so the law is found by variable
//! projection: minimise, over the law's four integers, the summed squared
//! residual of those fits. The search is a coarse grid followed by a
//! pattern search on the coded integers themselves (so the law found is one
//! the stream can carry), on at most [`SUBSAMPLE`] samples. Whether the law
//! pays, and the guarantee, are decided afterwards by the block fitter on
//! every sample.

use crate::linalg::{cholesky, cholesky_back as solve};
use crate::poly::{basis_values, Law, Segment, State, LAW_KNOT_UNIT, LAW_SPEED_UNIT, MAX_COEFS};
use crate::poly32::Prepared;
use alloc::collections::BTreeMap;
use alloc::vec::Vec;

/// Most samples a trial law is scored on.
pub(crate) const SUBSAMPLE: usize = 100;
/// Speed steps of the pattern search per knot step (the knots' scale is
/// 1/4096 of the segment, the speeds' 1/16384 of the cruise speed).
const SPEED_PER_KNOT: i32 = 1;

/// Grid points a law search descends from.
const LAW_STARTS: usize = 8;
/// Bubbles of the trial fits (plus the end-point terms).
const TRIAL_BUBBLES: usize = 10;

/// Scores already computed in one [`LawProblem::solve`], by law: the
/// pattern search comes back to points it has scored (the point it left,
/// the grid's laws that [`canonical`] makes equal), and a score depends on
/// the law alone, so a repeat is looked up, not refitted.
#[derive(Default)]
struct Scores {
    by_law: BTreeMap<u64, Option<f64>>,
    #[cfg(test)]
    fits: usize,
}

impl Scores {
    fn get(&mut self, p: &LawProblem<'_>, law: &Law, idx: &[usize]) -> Option<f64> {
        let key = u64::from(law.ta)
            | u64::from(law.te) << 16
            | u64::from(law.s0) << 32
            | u64::from(law.s1) << 48;
        *self.by_law.entry(key).or_insert_with(|| {
            #[cfg(test)]
            {
                self.fits += 1;
            }
            p.score(law, idx)
        })
    }
}

/// The samples and start states a law is fitted to.
pub(crate) struct LawProblem<'a> {
    /// Continuity order.
    pub r: usize,
    /// Sample times, already restricted to the segment.
    pub t: &'a [f64],
    /// Per member joint: its samples (same length as `t`) and start state.
    pub joints: Vec<(&'a [f64], State)>,
    /// Segment start and duration \[s\].
    pub t0: f64,
    pub dur: f64,
    /// Fit each joint's start position and path slope too (instead of
    /// inheriting them from its start state): the law for a row that a
    /// short row will lead into, whose end state is then set to match.
    pub free_start: bool,
}

/// Trial basis value `i` at `u`: with a free start, a constant and the
/// start slope `u(1 − u)²` come first.
fn trial_basis(r: usize, free: bool, u: f64, out: &mut [f64; MAX_COEFS], n: usize) {
    if free {
        let lead = if r == 0 { 1 } else { 2 };
        out[0] = 1.0;
        if lead == 2 {
            out[1] = u * (1.0 - u) * (1.0 - u);
        }
        basis_values(r, u, &mut out[lead..n]);
    } else {
        basis_values(r, u, &mut out[..n]);
    }
}

impl LawProblem<'_> {
    /// Summed squared residual of every joint's trial fit under `law`
    /// (`None` if a fit is singular).
    fn score(&self, law: &Law, idx: &[usize]) -> Option<f64> {
        self.fit(law, idx, TRIAL_BUBBLES, |_, _| {})
    }

    /// Leading terms of the free start: constant (and slope).
    fn lead(&self) -> usize {
        match (self.free_start, self.r) {
            (false, _) => 0,
            (true, 0) => 1,
            (true, _) => 2,
        }
    }

    /// [`Self::score`], handing each joint's coefficients to `each`.
    fn fit(
        &self,
        law: &Law,
        idx: &[usize],
        bubbles: usize,
        mut each: impl FnMut(usize, &[f64; MAX_COEFS]),
    ) -> Option<f64> {
        let n = self.lead() + self.r + 1 + bubbles;
        let mut rows: Vec<[f64; MAX_COEFS]> = Vec::with_capacity(idx.len());
        let mut tau = Vec::with_capacity(idx.len());
        let mut g = [[0.0; MAX_COEFS]; MAX_COEFS];
        for &i in idx {
            let tk = (self.t[i] - self.t0) / self.dur;
            let mut b = [0.0; MAX_COEFS];
            trial_basis(self.r, self.free_start, law.at(tk).0, &mut b, n);
            // Row a of the lower triangle: each entry's terms are added in
            // sample order, as a scalar loop would (the same sums), with
            // slices the compiler vectorises across the row.
            for (a, ga) in g.iter_mut().enumerate().take(n) {
                let ba = b[a];
                for (gc, &bc) in ga[..a + 1].iter_mut().zip(&b[..a + 1]) {
                    *gc += ba * bc;
                }
            }
            rows.push(b);
            tau.push(tk);
        }
        // Factor once for all joints.
        let mut l = g;
        if !cholesky(&mut l, n) {
            return None;
        }
        let cont = crate::poly::Continuity::from_order(self.r as u8)?;
        let mut total = 0.0;
        for (jn, &(q, start)) in self.joints.iter().enumerate() {
            let mut hold = Segment::hold(self.t0, self.dur, start, cont);
            hold.law = Some(*law);
            // Prepared once ([`Segment::pos_tau`] bit for bit).
            let hold = Prepared::new(&hold);
            let mut h = [0.0; MAX_COEFS];
            let mut yy = 0.0;
            let ys: Vec<f64> = idx
                .iter()
                .zip(&tau)
                .map(|(&i, &tk)| {
                    if self.free_start {
                        q[i]
                    } else {
                        q[i] - hold.pos(tk as f32)
                    }
                })
                .collect();
            for (b, &y) in rows.iter().zip(&ys) {
                yy += y * y;
                for (ha, &ba) in h[..n].iter_mut().zip(&b[..n]) {
                    *ha += ba * y;
                }
            }
            let mut c = h;
            solve(&l, &mut c, n);
            // Residual = yᵀy − hᵀc for the least-squares solution.
            let fit: f64 = (0..n).map(|a| h[a] * c[a]).sum();
            total += (yy - fit).max(0.0);
            each(jn, &c);
        }
        Some(total)
    }

    /// With a free start: each joint's fitted start state under `law`
    /// (position, and velocity \[rad/s\]), fitted to every sample with as
    /// many bubbles as a block may carry.
    pub(crate) fn start_states(&self, law: &Law) -> Option<Vec<State>> {
        // Every sample and the most bubbles a block may carry after the
        // lead terms: the start state is what the law row will inherit.
        let idx: Vec<usize> = (0..self.t.len()).collect();
        let mut out = alloc::vec![State::default(); self.joints.len()];
        let du0 = law.at(0.0).1;
        let bubbles = crate::poly::MAX_BUBBLES - self.lead();
        self.fit(law, &idx, bubbles, |j, c| {
            out[j].p = c[0];
            if self.lead() == 2 {
                out[j].v = c[1] * du0 / self.dur;
            }
        })?;
        Some(out)
    }

    fn subsample(&self) -> Vec<usize> {
        let m = self.t.len();
        let stride = m.div_ceil(SUBSAMPLE).max(1);
        (0..m)
            .step_by(stride)
            .chain(core::iter::once(m - 1))
            .collect()
    }

    /// Pattern search on the law's integers from `start`: every coordinate
    /// ± step, the step halved when nothing improves.
    fn descend(
        &self,
        start: (Law, f64),
        (step0, from_rest): (i32, bool),
        idx: &[usize],
        scores: &mut Scores,
    ) -> (Law, f64) {
        let mut best = start;
        let mut step = step0;
        while step >= 1 {
            let mut improved = false;
            let cur = best.0;
            for d in 0..4 {
                for sgn in [-1, 1] {
                    let mut x = [
                        i32::from(cur.ta),
                        i32::from(cur.te),
                        i32::from(cur.s0),
                        i32::from(cur.s1),
                    ];
                    // Speeds move in quarter steps of the knots' scale.
                    x[d] += sgn
                        * if d < 2 {
                            step
                        } else {
                            (step * SPEED_PER_KNOT).max(1)
                        };
                    if x[0] < 0 || x[1] < 0 || (from_rest && d == 2) {
                        continue;
                    }
                    let law = canonical(x[0] as u16, x[1] as u16, x[2], x[3]);
                    if law == cur || !law.is_valid() {
                        continue;
                    }
                    if let Some(s) = scores.get(self, &law, idx) {
                        if s < best.1 {
                            best = (law, s);
                            improved = true;
                        }
                    }
                }
            }
            if !improved {
                step /= 2;
            }
        }
        best
    }

    /// The best law found, with the RMS residual of its trial fits \[rad\];
    /// `None` if none could be scored. From `init` (a law found for a
    /// neighbouring problem) the grid is skipped and the pattern search
    /// starts finer.
    /// `hints`: likely knots (fractions of the segment, in (0, 1): the
    /// switch points the encoder detected), tried instead of a coarse grid.
    pub(crate) fn solve(
        &self,
        from_rest: bool,
        init: Option<Law>,
        hints: &[f64],
    ) -> Option<(Law, f64)> {
        let m = self.t.len();
        if m < 3 * (self.lead() + self.r + 1 + TRIAL_BUBBLES) {
            return None;
        }
        let idx = self.subsample();
        let k = f64::from(LAW_KNOT_UNIT);
        let v = f64::from(LAW_SPEED_UNIT);
        let make = |ta: f64, td: f64, s0: f64, s1: f64| {
            let ta = crate::math::round(ta * k) as u16;
            let te = crate::math::round((1.0 - td) * k) as u16;
            canonical(ta, te, (s0 * v) as i32, (s1 * v) as i32)
        };
        let s0s: &[f64] = if from_rest {
            &[0.0]
        } else {
            &[0.01, 0.02, 0.05, 0.1, 0.3, 1.0]
        };
        let mut scores = Scores::default();
        let mut score = |law: &Law| scores.get(self, law, &idx);
        let mut starts: Vec<(Law, f64)> = Vec::new();
        if let Some(l) = init {
            starts.extend(score(&l).map(|s| (l, s)));
        } else {
            // Knots at the detected switches, else a coarse grid.
            let (tas, tds): (Vec<f64>, Vec<f64>) = if hints.is_empty() {
                (
                    alloc::vec![0.0, 0.1, 0.2, 0.3, 0.4],
                    alloc::vec![0.6, 0.7, 0.8, 0.9, 1.0],
                )
            } else {
                (
                    core::iter::once(0.0).chain(hints.iter().copied()).collect(),
                    hints.iter().copied().chain(core::iter::once(1.0)).collect(),
                )
            };
            for &ta in &tas {
                for td in tds.iter().copied().filter(|&td| td >= ta) {
                    for &s0 in s0s {
                        for s1 in [0.0, 0.01, 0.02, 0.05, 0.1, 0.3] {
                            let l = make(ta, td, s0, s1);
                            starts.extend(score(&l).map(|s| (l, s)));
                        }
                    }
                }
            }
            // The landscape has several valleys (a late knot with a slow
            // end trades against an early one with a fast end): descend
            // from the best few grid points.
            starts.sort_by(|a, b| a.1.total_cmp(&b.1));
            starts.dedup_by_key(|x| x.0);
            starts.truncate(LAW_STARTS);
        }
        let step0 = if init.is_some() { 32 } else { 256 };
        let best = starts
            .into_iter()
            .map(|s| self.descend(s, (step0, from_rest), &idx, &mut scores))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let count = (self.joints.len() * idx.len()).max(1) as f64;
        best.map(|(l, sc)| (l, crate::math::sqrt(sc / count)))
    }
}

/// A valid law near the given integers (speeds clamped, knots shortened to
/// fit, speeds of absent phases 0).
fn canonical(ta: u16, te: u16, s0: i32, s1: i32) -> Law {
    let ta = ta.min(LAW_KNOT_UNIT - 1);
    let te = te.min(LAW_KNOT_UNIT - 1).min(LAW_KNOT_UNIT - ta);
    let clamp = |s: i32| s.clamp(0, i32::from(LAW_SPEED_UNIT)) as u16;
    Law {
        ta,
        te,
        s0: if ta > 0 { clamp(s0) } else { 0 },
        s1: if te > 0 { clamp(s1) } else { 0 },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two joints, paths under one trapezoidal law, on 400 samples from
    /// rest.
    fn problem<'a>(t: &'a [f64], q: &'a [[f64; 400]; 2]) -> LawProblem<'a> {
        LawProblem {
            r: 1,
            t,
            joints: q.iter().map(|c| (&c[..], State::default())).collect(),
            t0: 0.0,
            dur: 0.4,
            free_start: false,
        }
    }

    #[test]
    fn a_score_is_fitted_once_per_law_and_looked_up_the_same() {
        let t: Vec<f64> = (0..400).map(|k| k as f64 * 1e-3).collect();
        let truth = Law {
            ta: 1024,
            te: 1024,
            s0: 0,
            s1: 0,
        };
        let mut q = [[0.0; 400]; 2];
        for (k, &tk) in t.iter().enumerate() {
            let (u, _, _) = truth.at(tk / 0.4);
            // Paths with no slope at u = 0 (a law from rest starts the
            // segment at rest in u too).
            q[0][k] = 0.7 * u * u;
            q[1][k] = -0.3 * u * u * (3.0 - 2.0 * u);
        }
        let p = problem(&t, &q);
        let idx = p.subsample();
        let mut scores = Scores::default();
        let laws = [
            truth,
            canonical(900, 1100, 0, 0),
            // No ramp-up: no start speed, so these two are one law.
            canonical(0, 1024, 500, 0),
            canonical(0, 1024, 0, 0),
            truth,
        ];
        let got: Vec<Option<f64>> = laws.iter().map(|l| scores.get(&p, l, &idx)).collect();
        for (l, g) in laws.iter().zip(&got) {
            // Bit for bit what a fit gives.
            assert_eq!(g.map(f64::to_bits), p.score(l, &idx).map(f64::to_bits));
        }
        assert_eq!(scores.fits, 3, "three distinct laws, three fits");
        assert!(got[0].unwrap() < got[1].unwrap(), "{got:?}");
        // The search's residual is its law's fit, recomputed.
        let (found, rms) = p.solve(true, None, &[]).unwrap();
        let direct = p.score(&found, &idx).unwrap();
        assert_eq!(rms, (direct / (2 * idx.len()) as f64).sqrt());
        assert!(rms < 1e-3, "rms {rms} for {found:?}");
    }
}
