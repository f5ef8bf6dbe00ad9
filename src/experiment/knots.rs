//! The joint side of the industrial baselines: a drive that receives
//! position knots (set-points, or PVT records) and interpolates between them
//! with cubic Hermite segments, as interpolated-position drive modes do.
//! Knot velocities are the transmitted ones (PVT) or estimated from the
//! neighbours (Catmull–Rom, for set-point streams).

use mdlg_core::poly::State;

/// One knot: stream time \[s\], position \[rad\], velocity [rad/s] if sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Knot {
    /// Stream time \[s\].
    pub t: f64,
    /// Position \[rad\].
    pub p: f64,
    /// Velocity [rad/s], when the method transmits it.
    pub v: Option<f64>,
}

/// The cubic Hermite segment from `p0` to `p1` with end slopes `v0`, `v1`
/// (per unit of `s`), at `s` ∈ [0, 1]: value and first two derivatives in `s`.
pub fn hermite(p0: f64, v0: f64, p1: f64, v1: f64, s: f64) -> (f64, f64, f64) {
    let (s2, s3) = (s * s, s * s * s);
    let p = (2.0 * s3 - 3.0 * s2 + 1.0) * p0
        + (s3 - 2.0 * s2 + s) * v0
        + (-2.0 * s3 + 3.0 * s2) * p1
        + (s3 - s2) * v1;
    let dp = (6.0 * s2 - 6.0 * s) * p0
        + (3.0 * s2 - 4.0 * s + 1.0) * v0
        + (-6.0 * s2 + 6.0 * s) * p1
        + (3.0 * s2 - 2.0 * s) * v1;
    let ddp = (12.0 * s - 6.0) * p0
        + (6.0 * s - 4.0) * v0
        + (-12.0 * s + 6.0) * p1
        + (6.0 * s - 2.0) * v1;
    (p, dp, ddp)
}

/// Interpolating player for one joint.
#[derive(Debug, Clone, Default)]
pub struct KnotPlayer {
    knots: Vec<Knot>,
    last: Option<State>,
    /// Ticks at which the knot needed had not arrived.
    pub underruns: u64,
    /// Whether every knot of the stream has been received.
    pub complete: bool,
}

impl KnotPlayer {
    /// Appends a knot (knots arrive in time order).
    pub fn push(&mut self, k: Knot) {
        if self.knots.last().is_none_or(|l| k.t > l.t) {
            self.knots.push(k);
        }
    }

    fn velocity(&self, i: usize) -> f64 {
        let k = &self.knots[i];
        if let Some(v) = k.v {
            return v;
        }
        let n = self.knots.len();
        let (a, b) = match (i.checked_sub(1), i + 1 < n) {
            (Some(a), true) => (a, i + 1),
            (None, true) => (i, i + 1),
            (Some(a), false) => (a, i),
            (None, false) => return 0.0,
        };
        (self.knots[b].p - self.knots[a].p) / (self.knots[b].t - self.knots[a].t)
    }

    /// The reference at stream time `t` \[s\]: `None` until the first knot.
    /// A knot not yet received holds the last reference (an underrun).
    pub fn eval(&mut self, t: f64) -> Option<State> {
        let n = self.knots.len();
        if n == 0 {
            return self.last;
        }
        if t < self.knots[0].t {
            let s = State {
                p: self.knots[0].p,
                v: 0.0,
                a: 0.0,
            };
            self.last = Some(s);
            return self.last;
        }
        // Interval [i, i+1]; the velocity estimate at i+1 needs knot i+2.
        let i = self.knots.partition_point(|k| k.t <= t) - 1;
        let needs = if self.knots[i].v.is_some() {
            i + 1
        } else {
            i + 2
        };
        if i + 1 >= n || (needs >= n && !self.complete) {
            if self.complete && i + 1 >= n {
                let s = State {
                    p: self.knots[n - 1].p,
                    v: 0.0,
                    a: 0.0,
                };
                self.last = Some(s);
            } else {
                self.underruns += 1;
                if let Some(l) = self.last.as_mut() {
                    l.v = 0.0;
                    l.a = 0.0;
                }
            }
            return self.last;
        }
        let (k0, k1) = (self.knots[i], self.knots[i + 1]);
        let h = k1.t - k0.t;
        let (v0, v1) = (self.velocity(i) * h, self.velocity(i + 1) * h);
        let (p, dp, ddp) = hermite(k0.p, v0, k1.p, v1, (t - k0.t) / h);
        let st = State {
            p,
            v: dp / h,
            a: ddp / (h * h),
        };
        self.last = Some(st);
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hermite_reproduces_a_cubic_with_exact_velocities() {
        let f = |t: f64| 0.3 + 0.2 * t - 0.1 * t * t + 0.05 * t * t * t;
        let df = |t: f64| 0.2 - 0.2 * t + 0.15 * t * t;
        let mut p = KnotPlayer::default();
        for k in 0..5 {
            let t = k as f64 * 0.5;
            p.push(Knot {
                t,
                p: f(t),
                v: Some(df(t)),
            });
        }
        p.complete = true;
        for i in 0..200 {
            let t = i as f64 * 0.01;
            let s = p.eval(t).unwrap();
            assert!((s.p - f(t)).abs() < 1e-12 && (s.v - df(t)).abs() < 1e-12);
        }
    }
}
