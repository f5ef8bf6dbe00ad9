//! Planner-like joint trajectories, seeded, for measuring encoders on input
//! that is not the paper's circle.
//!
//! Three classes, each sampled at a fixed rate (default 1 ms), six joints:
//!
//! - [`Kind::Ptp`]: point-to-point moves between random targets with rests
//!   between them, as an online jerk-limited planner (Ruckig-like) makes
//!   them: every joint gets a seven-phase jerk-limited rest-to-rest profile,
//!   and the joints are *time*-synchronised (all end together; each joint's
//!   cruise velocity is lowered until its duration matches the slowest), so
//!   the joints' switch instants differ.
//! - [`Kind::Path`]: a natural cubic spline through random waypoints, timed
//!   by a reachability (TOPP-RA-like) time-optimal parametrisation under
//!   joint velocity and acceleration limits: the path velocity comes from a
//!   backward pass of the controllable set and a forward pass at the largest
//!   feasible path acceleration, so the joint accelerations are bang-bang
//!   (they jump where the limiting constraint switches).
//! - [`Kind::Demo`]: a human demonstration recorded by kinesthetic teaching:
//!   every joint is a sum of overlapping minimum-jerk sub-movements (the
//!   standard model of human reaching), quantised to a 22-bit encoder.
//!
//! Nothing here is tuned to the encoders; the limits are the same order as an
//! IRB 4600's joint speeds.

use mdlg_core::Trajectory;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

/// A class of generated trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Jerk-limited, time-synchronised point-to-point moves with rests.
    Ptp,
    /// Spline path with a time-optimal (bang-bang acceleration) time law.
    Path,
    /// Human demonstration: overlapping minimum-jerk sub-movements, 22-bit encoder.
    Demo,
}

impl Kind {
    /// Every kind.
    pub const ALL: [Kind; 3] = [Kind::Ptp, Kind::Path, Kind::Demo];

    /// `ptp`, `path`, `demo`.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Ptp => "ptp",
            Kind::Path => "path",
            Kind::Demo => "demo",
        }
    }

    /// The kind with this [`name`](Self::name).
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// Generator settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GenParams {
    /// Seed of every random draw.
    pub seed: u64,
    /// Approximate duration \[s\] (moves are whole).
    pub duration: f64,
    /// Sample interval \[s\].
    pub dt: f64,
}

impl Default for GenParams {
    fn default() -> Self {
        Self {
            seed: 1,
            duration: 20.0,
            dt: 1e-3,
        }
    }
}

/// Joints generated.
pub const JOINTS: usize = 6;
/// Velocity limits [rad/s] (IRB 4600-like).
pub const VMAX: [f64; JOINTS] = [2.9, 2.6, 2.6, 3.1, 3.1, 4.5];
/// Acceleration limits [rad/s²].
pub const AMAX: [f64; JOINTS] = [8.0, 7.0, 8.0, 15.0, 15.0, 20.0];
/// Jerk limits [rad/s³] (point-to-point moves).
pub const JMAX: [f64; JOINTS] = [60.0, 50.0, 60.0, 120.0, 120.0, 160.0];
/// Position range used for targets and waypoints \[rad\].
pub const RANGE: [f64; JOINTS] = [2.5, 1.2, 1.2, 3.0, 1.8, 3.0];

/// Generates a trajectory of `kind`.
pub fn generate(kind: Kind, p: &GenParams) -> Trajectory {
    let mut rng = Pcg64Mcg::seed_from_u64(p.seed ^ (kind as u64) << 32);
    let (t, q) = match kind {
        Kind::Ptp => ptp(&mut rng, p),
        Kind::Path => path(&mut rng, p),
        Kind::Demo => demo(&mut rng, p),
    };
    Trajectory::new(t, q).expect("generated samples are finite and increasing")
}

fn times(n: usize, dt: f64) -> Vec<f64> {
    (0..n).map(|k| k as f64 * dt).collect()
}

// ---------------------------------------------------------------- ptp

/// A seven-phase jerk-limited rest-to-rest profile: (duration, jerk) phases.
#[derive(Debug, Clone, Copy)]
struct Profile {
    phases: [(f64, f64); 7],
}

impl Profile {
    /// Time to reach cruise velocity `v` and the distance covered meanwhile.
    fn accel(v: f64, a: f64, j: f64) -> (f64, f64, f64) {
        if v * j >= a * a {
            let tj = a / j;
            let tc = v / a - tj;
            (tj, tc, v * (2.0 * tj + tc) / 2.0)
        } else {
            let tj = (v / j).sqrt();
            (tj, 0.0, v * tj)
        }
    }

    /// Rest-to-rest over `d ≥ 0` with cruise velocity at most `v`.
    fn new(d: f64, v: f64, a: f64, j: f64) -> Self {
        let sign = d.signum();
        let d = d.abs();
        let (mut tj, mut tc, dacc) = Self::accel(v, a, j);
        let mut vc = v;
        if 2.0 * dacc > d {
            // Cruise velocity not reached: the one whose ramps cover d.
            let (mut lo, mut hi) = (0.0, v);
            for _ in 0..80 {
                let mid = 0.5 * (lo + hi);
                if 2.0 * Self::accel(mid, a, j).2 > d {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            vc = lo;
            let r = Self::accel(vc, a, j);
            tj = r.0;
            tc = r.1;
        }
        let dacc = Self::accel(vc, a, j).2;
        let tv = if vc > 0.0 {
            ((d - 2.0 * dacc) / vc).max(0.0)
        } else {
            0.0
        };
        let js = sign * j;
        Self {
            phases: [
                (tj, js),
                (tc, 0.0),
                (tj, -js),
                (tv, 0.0),
                (tj, -js),
                (tc, 0.0),
                (tj, js),
            ],
        }
    }

    fn duration(&self) -> f64 {
        self.phases.iter().map(|p| p.0).sum()
    }

    /// Displacement at time `t` from the start (held after the end).
    fn at(&self, t: f64) -> f64 {
        let (mut p, mut v, mut a) = (0.0, 0.0, 0.0);
        let mut left = t.max(0.0);
        for &(dur, j) in &self.phases {
            let h = left.min(dur);
            p += v * h + a * h * h / 2.0 + j * h * h * h / 6.0;
            v += a * h + j * h * h / 2.0;
            a += j * h;
            left -= h;
            if left <= 0.0 {
                break;
            }
        }
        p
    }
}

/// The profile for `d` with limits (v, a, j) that lasts exactly `t` (≥ its fastest).
fn profile_lasting(d: f64, v: f64, a: f64, j: f64, t: f64) -> Profile {
    let fastest = Profile::new(d, v, a, j);
    if d == 0.0 || fastest.duration() >= t {
        return fastest;
    }
    let (mut lo, mut hi) = (1e-9, v);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if Profile::new(d, mid, a, j).duration() > t {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Profile::new(d, hi, a, j)
}

fn ptp(rng: &mut Pcg64Mcg, p: &GenParams) -> (Vec<f64>, Vec<Vec<f64>>) {
    // Move list: (start time, start pose, profiles).
    let mut pose: [f64; JOINTS] = core::array::from_fn(|j| rng.random_range(-0.5..0.5) * RANGE[j]);
    let start_pose = pose;
    let mut moves = Vec::new();
    let mut t = rng.random_range(0.2..0.6);
    while t < p.duration {
        // Some joints stay put in a move (as in pick-and-place).
        let target: [f64; JOINTS] = core::array::from_fn(|j| {
            if rng.random::<f64>() < 0.2 {
                pose[j]
            } else {
                rng.random_range(-1.0..1.0) * RANGE[j]
            }
        });
        // Scaled limits per move, as a user's speed override would.
        let scale = rng.random_range(0.3..1.0);
        let lim = |j: usize| (VMAX[j] * scale, AMAX[j] * scale, JMAX[j] * scale);
        let tmax = (0..JOINTS)
            .map(|j| {
                let (v, a, jj) = lim(j);
                Profile::new(target[j] - pose[j], v, a, jj).duration()
            })
            .fold(0.0, f64::max);
        let profiles: [Profile; JOINTS] = core::array::from_fn(|j| {
            let (v, a, jj) = lim(j);
            profile_lasting(target[j] - pose[j], v, a, jj, tmax)
        });
        moves.push((t, pose, profiles));
        pose = target;
        t += tmax + rng.random_range(0.1..1.0);
    }
    let n = (t / p.dt).ceil() as usize + 1;
    let ts = times(n, p.dt);
    let mut q: Vec<Vec<f64>> = (0..JOINTS).map(|_| Vec::with_capacity(n)).collect();
    let mut m = 0usize;
    for &tk in &ts {
        while m + 1 < moves.len() && tk >= moves[m + 1].0 {
            m += 1;
        }
        for j in 0..JOINTS {
            let v = match moves.get(m) {
                Some((t0, p0, prof)) if tk >= *t0 => p0[j] + prof[j].at(tk - t0),
                _ => start_pose[j],
            };
            q[j].push(v);
        }
    }
    (ts, q)
}

// ---------------------------------------------------------------- path

/// A natural cubic spline through `y` at uniform knots on [0, 1].
struct Spline {
    y: Vec<f64>,
    /// Second derivatives at the knots.
    m: Vec<f64>,
}

impl Spline {
    fn natural(y: Vec<f64>) -> Self {
        let n = y.len();
        let h = 1.0 / (n - 1) as f64;
        // Tridiagonal system for the interior second derivatives, solved by
        // the Thomas algorithm (an LU factorisation of the band).
        let mut m = vec![0.0; n];
        if n > 2 {
            let k = n - 2;
            let mut c = vec![0.0; k];
            let mut d = vec![0.0; k];
            for i in 0..k {
                let rhs = 6.0 * (y[i + 2] - 2.0 * y[i + 1] + y[i]) / (h * h);
                let (a, b, cc) = (1.0, 4.0, 1.0);
                if i == 0 {
                    c[i] = cc / b;
                    d[i] = rhs / b;
                } else {
                    let w = b - a * c[i - 1];
                    c[i] = cc / w;
                    d[i] = (rhs - a * d[i - 1]) / w;
                }
            }
            for i in (0..k).rev() {
                m[i + 1] = d[i] - if i + 1 < k { c[i] * m[i + 2] } else { 0.0 };
            }
        }
        Self { y, m }
    }

    /// Value, first and second derivative at `s ∈ [0, 1]`.
    fn eval(&self, s: f64) -> (f64, f64, f64) {
        let n = self.y.len();
        let h = 1.0 / (n - 1) as f64;
        let i = ((s / h) as usize).min(n - 2);
        let (a, b) = (i as f64 * h, (i + 1) as f64 * h);
        let (ya, yb, ma, mb) = (self.y[i], self.y[i + 1], self.m[i], self.m[i + 1]);
        let (u, w) = (b - s, s - a);
        let p = ma * u * u * u / (6.0 * h)
            + mb * w * w * w / (6.0 * h)
            + (ya / h - ma * h / 6.0) * u
            + (yb / h - mb * h / 6.0) * w;
        let d1 = -ma * u * u / (2.0 * h) + mb * w * w / (2.0 * h) - (ya / h - ma * h / 6.0)
            + (yb / h - mb * h / 6.0);
        let d2 = ma * u / h + mb * w / h;
        (p, d1, d2)
    }
}

fn path(rng: &mut Pcg64Mcg, p: &GenParams) -> (Vec<f64>, Vec<Vec<f64>>) {
    let mut ts = vec![0.0];
    let mut q: Vec<Vec<f64>> = vec![Vec::new(); JOINTS];
    let mut pose: [f64; JOINTS] = core::array::from_fn(|j| rng.random_range(-0.5..0.5) * RANGE[j]);
    for j in 0..JOINTS {
        q[j].push(pose[j]);
    }
    // Several paths, each from rest to rest, with a rest between them.
    while *ts.last().expect("non-empty") < p.duration {
        let wp = rng.random_range(4..8usize);
        let splines: Vec<Spline> = (0..JOINTS)
            .map(|j| {
                let mut y = vec![pose[j]];
                for _ in 1..wp {
                    y.push(rng.random_range(-1.0..1.0) * RANGE[j]);
                }
                Spline::natural(y)
            })
            .collect();
        let scale = rng.random_range(0.4..1.0);
        let vmax: [f64; JOINTS] = core::array::from_fn(|j| VMAX[j] * scale);
        let amax: [f64; JOINTS] = core::array::from_fn(|j| AMAX[j] * scale);
        let (x, tg) = time_optimal(&splines, &vmax, &amax);
        sample_path(&splines, (&x, &tg), p.dt, (&mut ts, &mut q));
        for j in 0..JOINTS {
            pose[j] = splines[j].eval(1.0).0;
        }
        // Rest.
        let rest = (rng.random_range(0.2..1.0) / p.dt) as usize;
        let tl = *ts.last().expect("non-empty");
        for r in 1..=rest {
            ts.push(tl + r as f64 * p.dt);
            for j in 0..JOINTS {
                q[j].push(pose[j]);
            }
        }
    }
    (ts, q)
}

/// Grid points of the path parameter `s ∈ [0, 1]` in [`time_optimal`].
const PATH_GRID: usize = 2000;

/// The time-optimal profile along `splines` under per-joint velocity and
/// acceleration limits, from rest to rest (a backward pass for the largest
/// ṡ² from which rest at the end stays reachable, then a forward pass at
/// the largest feasible path acceleration): ṡ² at each of the
/// [`PATH_GRID`] + 1 grid points, and the time at each.
fn time_optimal(
    splines: &[Spline],
    vmax: &[f64; JOINTS],
    amax: &[f64; JOINTS],
) -> (Vec<f64>, Vec<f64>) {
    let grid = PATH_GRID;
    let ds = 1.0 / grid as f64;
    let derivs: Vec<[(f64, f64); JOINTS]> = (0..=grid)
        .map(|i| {
            core::array::from_fn(|j| {
                let (_, d1, d2) = splines[j].eval(i as f64 * ds);
                (d1, d2)
            })
        })
        .collect();
    // Path-acceleration bounds at grid point i for ṡ² = x, or None if x is infeasible.
    let ubounds = |i: usize, x: f64| -> Option<(f64, f64)> {
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for j in 0..JOINTS {
            let (d1, d2) = derivs[i][j];
            if d1.abs() * x.sqrt() > vmax[j] * (1.0 + 1e-12) {
                return None;
            }
            if d1.abs() < 1e-9 {
                if (d2 * x).abs() > amax[j] {
                    return None;
                }
                continue;
            }
            let a = (-amax[j] - d2 * x) / d1;
            let b = (amax[j] - d2 * x) / d1;
            lo = lo.max(a.min(b));
            hi = hi.min(a.max(b));
        }
        (lo <= hi).then_some((lo, hi))
    };
    // Backward pass: the largest x at each point from which rest at the end stays reachable.
    let mut xb = vec![0.0; grid + 1];
    for i in (0..grid).rev() {
        let ok = |x: f64| match ubounds(i, x) {
            Some((lo, _)) => x + 2.0 * ds * lo <= xb[i + 1],
            None => false,
        };
        let mut hi = 1.0;
        while ok(hi) && hi < 1e6 {
            hi *= 2.0;
        }
        let mut lo = 0.0;
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if ok(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        xb[i] = lo;
    }
    // Forward pass at the largest feasible path acceleration.
    let mut x = vec![0.0; grid + 1];
    for i in 0..grid {
        let u = ubounds(i, x[i]).map_or(0.0, |b| b.1);
        x[i + 1] = (x[i] + 2.0 * ds * u).clamp(0.0, xb[i + 1]);
    }
    // Time at each grid point; then sample s(t) with constant s̈ per interval.
    let mut tg = vec![0.0; grid + 1];
    for i in 0..grid {
        let v = x[i].sqrt() + x[i + 1].sqrt();
        tg[i + 1] = tg[i] + if v > 0.0 { 2.0 * ds / v } else { 0.0 };
    }
    (x, tg)
}

/// Appends the samples of one path, every `dt` from the end of `ts`, on
/// the profile `(x, tg)` of [`time_optimal`] (constant s̈ per interval).
fn sample_path(
    splines: &[Spline],
    (x, tg): (&[f64], &[f64]),
    dt: f64,
    (ts, q): (&mut Vec<f64>, &mut [Vec<f64>]),
) {
    let t0 = *ts.last().expect("non-empty");
    let grid = PATH_GRID;
    let ds = 1.0 / grid as f64;
    let total = tg[grid];
    let mut i = 0usize;
    let mut k = 1usize;
    loop {
        let tl = k as f64 * dt;
        if tl > total {
            break;
        }
        while i + 1 < grid && tg[i + 1] < tl {
            i += 1;
        }
        let h = tg[i + 1] - tg[i];
        let tau = tl - tg[i];
        let (sd0, sd1) = (x[i].sqrt(), x[i + 1].sqrt());
        let acc = if h > 0.0 { (sd1 - sd0) / h } else { 0.0 };
        let s = (i as f64 * ds + sd0 * tau + acc * tau * tau / 2.0).clamp(0.0, 1.0);
        ts.push(t0 + tl);
        for j in 0..JOINTS {
            q[j].push(splines[j].eval(s).0);
        }
        k += 1;
    }
}

// ---------------------------------------------------------------- demo

/// Minimum-jerk position profile 10τ³ − 15τ⁴ + 6τ⁵ on τ ∈ [0, 1], clamped.
fn min_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)
}

/// Encoder resolution of the demonstration: 22 bits per revolution \[rad\].
pub const DEMO_COUNT: f64 = core::f64::consts::TAU / (1u64 << 22) as f64;

fn demo(rng: &mut Pcg64Mcg, p: &GenParams) -> (Vec<f64>, Vec<Vec<f64>>) {
    let n = (p.duration / p.dt).round() as usize + 1;
    let ts = times(n, p.dt);
    let mut q = Vec::with_capacity(JOINTS);
    for j in 0..JOINTS {
        // Sub-movements: onset, duration, amplitude.
        let mut subs = Vec::new();
        let mut t = rng.random_range(0.0..0.8);
        while t < p.duration - 0.5 {
            let d = rng.random_range(0.4..1.5);
            let amp = rng.random_range(-0.35..0.35) * RANGE[j];
            subs.push((t, d, amp));
            // Overlap: the next one may start before this one ends.
            t += d * rng.random_range(0.3..1.4);
        }
        let base = rng.random_range(-0.3..0.3) * RANGE[j];
        let col = ts
            .iter()
            .map(|&tk| {
                let v: f64 = subs
                    .iter()
                    .map(|&(t0, d, a)| a * min_jerk((tk - t0) / d))
                    .sum::<f64>()
                    + base;
                (v / DEMO_COUNT).round() * DEMO_COUNT
            })
            .collect();
        q.push(col);
    }
    (ts, q)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn max_deriv(traj: &Trajectory, j: usize, order: usize) -> f64 {
        let dt = traj.mean_dt();
        let mut x: Vec<f64> = traj.joint(j).to_vec();
        for _ in 0..order {
            x = x.windows(2).map(|w| (w[1] - w[0]) / dt).collect();
        }
        x.iter().fold(0.0f64, |m, v| m.max(v.abs()))
    }

    #[test]
    fn ptp_respects_velocity_and_acceleration_limits_and_rests() {
        let tr = generate(Kind::Ptp, &GenParams::default());
        assert!(tr.duration() >= 20.0);
        for j in 0..JOINTS {
            assert!(
                max_deriv(&tr, j, 1) <= VMAX[j] * 1.001,
                "joint {j} velocity"
            );
            assert!(
                max_deriv(&tr, j, 2) <= AMAX[j] * 1.01,
                "joint {j} acceleration"
            );
            assert!(max_deriv(&tr, j, 3) <= JMAX[j] * 1.05, "joint {j} jerk");
        }
        // Rests: runs of samples where no joint moves.
        let still = (1..tr.len())
            .filter(|&k| (0..JOINTS).all(|j| tr.joint(j)[k] == tr.joint(j)[k - 1]))
            .count();
        assert!(still > 1000, "{still} still samples");
    }

    #[test]
    fn profile_covers_its_distance_and_synchronises() {
        for &(d, t) in &[(1.0, 0.0), (0.01, 0.0), (-2.0, 3.0), (0.3, 2.5)] {
            let p = profile_lasting(d, 2.0, 8.0, 60.0, t);
            assert!((p.at(p.duration()) - d).abs() < 1e-9, "{d}");
            if t > 0.0 {
                assert!((p.duration() - t).abs() < 1e-6, "{d}: {}", p.duration());
            }
        }
    }

    #[test]
    fn path_respects_limits() {
        let tr = generate(Kind::Path, &GenParams::default());
        assert!(tr.duration() >= 20.0);
        for j in 0..JOINTS {
            assert!(max_deriv(&tr, j, 1) <= VMAX[j] * 1.01, "joint {j} velocity");
            assert!(
                max_deriv(&tr, j, 2) <= AMAX[j] * 1.1,
                "joint {j} acceleration"
            );
        }
    }

    #[test]
    fn spline_interpolates_its_knots() {
        let s = Spline::natural(vec![0.0, 1.0, -1.0, 0.5]);
        for (i, y) in [0.0, 1.0, -1.0, 0.5].iter().enumerate() {
            assert!((s.eval(i as f64 / 3.0).0 - y).abs() < 1e-12);
        }
        assert!(s.eval(0.0).2.abs() < 1e-12 && s.eval(1.0).2.abs() < 1e-12);
    }

    #[test]
    fn demo_is_quantised_and_seeded() {
        let a = generate(Kind::Demo, &GenParams::default());
        let b = generate(Kind::Demo, &GenParams::default());
        assert_eq!(a, b);
        let c = generate(
            Kind::Demo,
            &GenParams {
                seed: 2,
                ..GenParams::default()
            },
        );
        assert_ne!(a, c);
        for &v in a.joint(0) {
            let z = v / DEMO_COUNT;
            assert!((z - z.round()).abs() < 1e-6);
        }
    }
}
