//! What a user compares MDLg against, each built into real CAN-FD frames and
//! rebuilt from those frames alone, so that bits and errors are measured the
//! same way for every method.
//!
//! Every baseline meets `tol` at every input sample *after* its own
//! quantisation (checked while encoding, and measured again on the decoded
//! frames by [`compare`]). The f32 baselines are given the most favourable
//! framing there is: per joint, their values are packed back to back into
//! 64-byte frames (16 values each, identifier [`Kind::id_base`] `+ joint`)
//! with **no header at all**; the receiver is assumed to know the layout. Only the
//! last frame of a joint is padded (with 0xFF bytes, a NaN the decoder skips)
//! to the next valid CAN-FD length.
//!
//! - [`Kind::Pvt`]: 8-byte position-velocity-time records as drives' PVT
//!   modes take them: position i32 (1e-8 rad), velocity 24-bit (1e-6 rad/s),
//!   time u8 (ms since the previous knot); the drive interpolates cubic
//!   Hermite. Knots per joint, greedy farthest (≤ 255 ms) with the data's
//!   own velocity. Eight records per 64-byte frame.
//! - [`Kind::Chebyshev`]: piecewise Chebyshev series per joint, one degree
//!   per joint (the cheapest of 2 ..= 12), segments greedy farthest; values:
//!   the degree, then per segment its duration and `degree + 1` coefficients
//!   (least squares by QR).
//! - [`Kind::BSpline`]: a uniform cubic B-spline per joint with the fewest
//!   knots that meet `tol` (least squares by a banded Cholesky factorisation);
//!   values: the knot spacing, then the coefficients.
//! - [`Kind::DecimatedLinear`], [`Kind::DecimatedCubic`]: set-points every
//!   `m` samples, the largest `m` that meets `tol`, interpolated at the
//!   drive linearly or by a Catmull-Rom cubic; values: the period, then the
//!   set-points.
//!
//! The crate also holds the figures every report prints, computed one way
//! ([`tally`]: frame tallies, error statistics, candump logs), and the PVT
//! record codec the `circle` experiment shares ([`pvt`]).
//!
//! None of them is continuous in velocity by construction except PVT and
//! the B-spline (C2), which is an advantage MDLg does not take.

#![forbid(unsafe_code)]

pub mod pvt;
pub mod tally;

use mdlg_core::Trajectory;
use mdlg_wire::frame::round_up_len;
use mdlg_wire::FdFrame;
use nalgebra::{DMatrix, DVector};

/// A baseline transport.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Position-velocity-time records.
    Pvt,
    /// Piecewise Chebyshev series, f32.
    Chebyshev,
    /// Uniform cubic B-spline, f32.
    BSpline,
    /// Decimated set-points, linear interpolation, f32.
    DecimatedLinear,
    /// Decimated set-points, Catmull-Rom interpolation, f32.
    DecimatedCubic,
}

impl Kind {
    /// Every baseline.
    pub const ALL: [Kind; 5] = [
        Kind::Pvt,
        Kind::Chebyshev,
        Kind::BSpline,
        Kind::DecimatedLinear,
        Kind::DecimatedCubic,
    ];

    /// First identifier of this baseline's per-joint frames
    /// (`id_base() + joint`, 16 joints at most), so that a log says which
    /// baseline it holds.
    pub fn id_base(self) -> u16 {
        match self {
            Kind::Pvt => 0x190,
            Kind::Chebyshev => 0x1A0,
            Kind::BSpline => 0x1B0,
            Kind::DecimatedLinear => 0x1C0,
            Kind::DecimatedCubic => 0x1D0,
        }
    }

    /// The baseline whose identifiers include `id`.
    pub fn from_id(id: u16) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|k| (k.id_base()..k.id_base() + 16).contains(&id))
    }

    /// Name in reports.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Pvt => "pvt",
            Kind::Chebyshev => "chebyshev-f32",
            Kind::BSpline => "bspline-f32",
            Kind::DecimatedLinear => "decimated-linear-f32",
            Kind::DecimatedCubic => "decimated-cubic-f32",
        }
    }
}

/// First identifier of the paper method's per-joint frames (`0x1E0 + joint`).
pub const ID_PAPER: u16 = 0x1E0;
use crate::pvt::PvtRecord;
pub use crate::pvt::{PVT_P_UNIT, PVT_V_UNIT};

/// Why a baseline could not encode or decode.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BaselineError {
    /// `tol` not finite and positive.
    #[error("tolerance {0} out of range")]
    BadTolerance(f64),
    /// More than 16 joints.
    #[error("{0} joints: the baselines carry at most 16")]
    TooManyJoints(usize),
    /// A joint's value stream is empty or inconsistent.
    #[error("joint {joint}: {what}")]
    Malformed {
        /// Joint.
        joint: usize,
        /// What is wrong.
        what: &'static str,
    },
    /// A value cannot be represented (PVT range, a sample interval above 255 ms).
    #[error("joint {joint}: {what}")]
    Range {
        /// Joint.
        joint: usize,
        /// What is out of range.
        what: &'static str,
    },
}

/// A baseline's frames.
#[derive(Debug, Clone)]
pub struct Encoded {
    /// Which baseline.
    pub kind: Kind,
    /// The frames, joint by joint.
    pub frames: Vec<FdFrame>,
    /// Numbers sent (f32 values or PVT records' fields).
    pub numbers: u64,
}

/// Encodes `traj` (times relative to its first sample) with `kind` so that
/// the decoded frames meet `tol` at every sample.
pub fn encode(kind: Kind, traj: &Trajectory, tol: f64) -> Result<Encoded, BaselineError> {
    if !(tol.is_finite() && tol > 0.0) {
        return Err(BaselineError::BadTolerance(tol));
    }
    if traj.joints() > 16 {
        return Err(BaselineError::TooManyJoints(traj.joints()));
    }
    let t0 = traj.times()[0];
    let t: Vec<f64> = traj.times().iter().map(|x| x - t0).collect();
    let mut frames = Vec::new();
    let mut numbers = 0u64;
    for j in 0..traj.joints() {
        let q = traj.joint(j);
        let id = kind.id_base() + j as u16;
        match kind {
            Kind::Pvt => {
                let recs = pvt_encode(&t, q, tol, j)?;
                numbers += 3 * recs.len() as u64;
                let bytes: Vec<u8> = recs.iter().flat_map(|r| r.bytes()).collect();
                push_frames(&mut frames, id, &bytes, 0x00);
            }
            _ => {
                let vals = match kind {
                    Kind::Chebyshev => cheb_encode(&t, q, tol),
                    Kind::BSpline => bspline_encode(&t, q, tol),
                    Kind::DecimatedLinear => decimate_encode(&t, q, tol, false),
                    _ => decimate_encode(&t, q, tol, true),
                }
                .ok_or(BaselineError::Range {
                    joint: j,
                    what: "f32 values cannot meet the tolerance",
                })?;
                numbers += vals.len() as u64;
                let bytes: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
                push_frames(&mut frames, id, &bytes, 0xFF);
            }
        }
    }
    Ok(Encoded {
        kind,
        frames,
        numbers,
    })
}

/// Rebuilds `joints` joints at `times` (relative to the stream start) from
/// `kind`'s frames alone.
pub fn decode(
    kind: Kind,
    frames: &[FdFrame],
    joints: usize,
    times: &[f64],
) -> Result<Vec<Vec<f64>>, BaselineError> {
    (0..joints)
        .map(|j| {
            let id = kind.id_base() + j as u16;
            let bytes: Vec<u8> = frames
                .iter()
                .filter(|f| f.id() == id)
                .flat_map(|f| f.data().iter().copied())
                .collect();
            if kind == Kind::Pvt {
                let recs: Vec<PvtRecord> = bytes
                    .chunks_exact(8)
                    .enumerate()
                    .map(|(i, c)| PvtRecord::from_bytes(c, i == 0))
                    .take_while(Option::is_some)
                    .flatten()
                    .collect();
                let knots = pvt_knots(&recs);
                if knots.is_empty() {
                    return Err(BaselineError::Malformed {
                        joint: j,
                        what: "no PVT record",
                    });
                }
                Ok(times.iter().map(|&t| pvt_eval(&knots, t)).collect())
            } else {
                let vals: Vec<f32> = bytes
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .filter(|v| !v.is_nan())
                    .collect();
                let model = F32Model::parse(kind, &vals).ok_or(BaselineError::Malformed {
                    joint: j,
                    what: "value stream does not parse",
                })?;
                Ok(times.iter().map(|&t| model.eval(t)).collect())
            }
        })
        .collect()
}

fn push_frames(out: &mut Vec<FdFrame>, id: u16, bytes: &[u8], pad: u8) {
    for chunk in bytes.chunks(64) {
        let len = round_up_len(chunk.len()).unwrap_or(64);
        let mut d = [pad; 64];
        d[..chunk.len()].copy_from_slice(chunk);
        out.push(FdFrame::new(id, &d[..len]).expect("valid length"));
    }
}

/// Largest |f(tₖ) − qₖ| over `lo..hi`; a NaN or infinite value counts as infinite.
fn max_err(t: &[f64], q: &[f64], lo: usize, hi: usize, f: impl Fn(f64) -> f64) -> f64 {
    (lo..hi).fold(0.0, |m, k| {
        let e = (f(t[k]) - q[k]).abs();
        if e.is_finite() {
            m.max(e)
        } else {
            f64::INFINITY
        }
    })
}

/// Exponential then binary search for the largest `len` in `lo..=hi` with
/// `ok(len)`, assuming `ok(lo)`; `ok` need not be monotone, the result passes.
fn largest(lo: usize, hi: usize, ok: impl Fn(usize) -> bool) -> usize {
    let mut good = lo;
    let mut step = 1;
    let mut bad = None;
    while good < hi {
        let c = (good + step).min(hi);
        if ok(c) {
            good = c;
            step *= 2;
        } else {
            bad = Some(c);
            break;
        }
    }
    if let Some(mut b) = bad {
        while b > good + 1 {
            let mid = (good + b) / 2;
            if ok(mid) {
                good = mid;
            } else {
                b = mid;
            }
        }
    }
    good
}

// ------------------------------------------------------------------ PVT

/// Knots (time \[s\], position, velocity) of a record list.
fn pvt_knots(recs: &[PvtRecord]) -> Vec<(f64, f64, f64)> {
    let mut ms = 0u64;
    recs.iter()
        .map(|r| {
            ms += u64::from(r.dt_ms);
            (
                ms as f64 * 1e-3,
                f64::from(r.p) * PVT_P_UNIT,
                f64::from(r.v) * PVT_V_UNIT,
            )
        })
        .collect()
}

fn hermite(a: (f64, f64, f64), b: (f64, f64, f64), t: f64) -> f64 {
    let h = b.0 - a.0;
    let s = ((t - a.0) / h).clamp(0.0, 1.0);
    let (s2, s3) = (s * s, s * s * s);
    (2.0 * s3 - 3.0 * s2 + 1.0) * a.1
        + (s3 - 2.0 * s2 + s) * h * a.2
        + (-2.0 * s3 + 3.0 * s2) * b.1
        + (s3 - s2) * h * b.2
}

fn pvt_eval(knots: &[(f64, f64, f64)], t: f64) -> f64 {
    if t <= knots[0].0 {
        return knots[0].1;
    }
    let i = knots.partition_point(|k| k.0 < t);
    if i >= knots.len() {
        return knots[knots.len() - 1].1;
    }
    hermite(knots[i - 1], knots[i], t)
}

fn pvt_encode(
    t: &[f64],
    q: &[f64],
    tol: f64,
    joint: usize,
) -> Result<Vec<PvtRecord>, BaselineError> {
    let n = t.len();
    let range = BaselineError::Range {
        joint,
        what:
            "position or velocity beyond the PVT record's range, or tol not met on a 1 ms knot grid",
    };
    // The data's slope at sample k (one-sided at the ends).
    let vel = |k: usize| -> f64 {
        if n < 2 {
            0.0
        } else if k == 0 {
            (q[1] - q[0]) / (t[1] - t[0])
        } else if k + 1 >= n {
            (q[n - 1] - q[n - 2]) / (t[n - 1] - t[n - 2])
        } else {
            (q[k + 1] - q[k - 1]) / (t[k + 1] - t[k - 1])
        }
    };
    // The data's value and slope at time x: cubic Hermite through the
    // bracketing samples (exact at the samples), held beyond the ends.
    let at = |x: f64| -> (f64, f64) {
        if n < 2 || x <= t[0] {
            return (q[0], if n < 2 { 0.0 } else { vel(0) });
        }
        if x >= t[n - 1] {
            return (q[n - 1], 0.0);
        }
        let k = t.partition_point(|&s| s <= x) - 1;
        let (a, b) = ((t[k], q[k], vel(k)), (t[k + 1], q[k + 1], vel(k + 1)));
        let h = b.0 - a.0;
        let s = (x - a.0) / h;
        let d = (6.0 * s * s - 6.0 * s) * a.1
            + (3.0 * s * s - 4.0 * s + 1.0) * h * a.2
            + (-6.0 * s * s + 6.0 * s) * b.1
            + (3.0 * s * s - 2.0 * s) * h * b.2;
        (hermite(a, b, x), d / h)
    };
    // Knots on the drive's 1 ms grid, whatever the sample times.
    let rec_at = |ms: u64, dt_ms: u8| -> Option<PvtRecord> {
        let (p, v) = at(ms as f64 * 1e-3);
        let p = (p / PVT_P_UNIT).round();
        let vz = (v / PVT_V_UNIT).round();
        (p.abs() < 2.1e9 && vz.abs() < 8.3e6).then_some(PvtRecord {
            p: p as i32,
            v: vz as i32,
            dt_ms,
        })
    };
    let end_ms = (t[n - 1] * 1e3 - 1e-6).ceil().max(0.0) as u64;
    let mut recs = vec![rec_at(0, 0).ok_or(range.clone())?];
    let mut ms_a = 0u64;
    // Sample 0 is the first knot's own position.
    let k0 = (recs[0].p as f64 * PVT_P_UNIT - q[0]).abs();
    if k0 > tol {
        return Err(range);
    }
    while ms_a < end_ms {
        let ta = ms_a as f64 * 1e-3;
        let lo = t.partition_point(|&s| s <= ta + 1e-9);
        let fits = |d: usize| -> bool {
            let mb = ms_a + d as u64;
            let Some(rb) = rec_at(mb, d as u8) else {
                return false;
            };
            let k = pvt_knots(&[recs[recs.len() - 1], rb]);
            let ka = (ta, k[0].1, k[0].2);
            let kb = (mb as f64 * 1e-3, k[1].1, k[1].2);
            let hi = t.partition_point(|&s| s <= kb.0 + 1e-9);
            max_err(t, q, lo, hi, |x| hermite(ka, kb, x)) <= tol
        };
        let most = 255usize.min((end_ms - ms_a) as usize);
        if !fits(1) {
            return Err(range);
        }
        let d = largest(1, most, fits);
        recs.push(rec_at(ms_a + d as u64, d as u8).ok_or(range.clone())?);
        ms_a += d as u64;
    }
    Ok(recs)
}

// ------------------------------------------------------------------ f32 models

/// A parsed f32 value stream of one joint.
enum F32Model {
    Cheb {
        /// (start, end, coefficients) per segment.
        segs: Vec<(f64, f64, Vec<f64>)>,
    },
    Spline {
        h: f64,
        c: Vec<f64>,
    },
    Decimated {
        period: f64,
        y: Vec<f64>,
        cubic: bool,
    },
}

impl F32Model {
    fn parse(kind: Kind, v: &[f32]) -> Option<Self> {
        let (&head, rest) = v.split_first()?;
        let head = f64::from(head);
        match kind {
            Kind::Chebyshev => {
                if !((0.0..=30.0).contains(&head) && head.fract() == 0.0) {
                    return None;
                }
                let per = head as usize + 2;
                if rest.is_empty() || rest.len() % per != 0 {
                    return None;
                }
                let mut t = 0.0;
                let segs = rest
                    .chunks_exact(per)
                    .map(|c| {
                        let dur = f64::from(c[0]);
                        let s = (t, t + dur, c[1..].iter().map(|&x| f64::from(x)).collect());
                        t += dur;
                        s
                    })
                    .collect::<Vec<_>>();
                segs.iter()
                    .all(|s| s.1 > s.0)
                    .then_some(Self::Cheb { segs })
            }
            Kind::BSpline => (head > 0.0 && rest.len() >= 4).then(|| Self::Spline {
                h: head,
                c: rest.iter().map(|&x| f64::from(x)).collect(),
            }),
            Kind::DecimatedLinear | Kind::DecimatedCubic => {
                (head > 0.0 && !rest.is_empty()).then(|| Self::Decimated {
                    period: head,
                    y: rest.iter().map(|&x| f64::from(x)).collect(),
                    cubic: kind == Kind::DecimatedCubic,
                })
            }
            Kind::Pvt => None,
        }
    }

    fn eval(&self, t: f64) -> f64 {
        match self {
            Self::Cheb { segs } => {
                // The first segment whose end is not before t (a boundary
                // sample belongs to the segment it ends), else the last.
                let i = segs
                    .partition_point(|s| s.1 + BOUNDARY_SLACK < t)
                    .min(segs.len() - 1);
                let (a, b, c) = &segs[i];
                cheb_eval(c, (2.0 * (t - a) / (b - a) - 1.0).clamp(-1.0, 1.0))
            }
            Self::Spline { h, c } => bspline_eval(*h, c, t),
            Self::Decimated { period, y, cubic } => decimated_eval(*period, y, *cubic, t),
        }
    }
}

/// A sample this close past a segment's end still belongs to it \[s\]: f32
/// durations round the boundaries by far less than a sample interval.
const BOUNDARY_SLACK: f64 = 1e-5;

fn cheb_eval(c: &[f64], x: f64) -> f64 {
    // Clenshaw.
    let (mut b1, mut b2) = (0.0, 0.0);
    for &ck in c.iter().skip(1).rev() {
        let b0 = 2.0 * x * b1 - b2 + ck;
        b2 = b1;
        b1 = b0;
    }
    x * b1 - b2 + c[0]
}

fn cheb_fit(t: &[f64], q: &[f64], a: f64, b: f64, deg: usize) -> Option<Vec<f64>> {
    let m = t.len();
    let n = (deg + 1).min(m);
    let mut mat = DMatrix::<f64>::zeros(m, n);
    for (r, &tk) in t.iter().enumerate() {
        let x = (2.0 * (tk - a) / (b - a) - 1.0).clamp(-1.0, 1.0);
        let (mut p0, mut p1) = (1.0, x);
        for k in 0..n {
            mat[(r, k)] = if k == 0 { 1.0 } else { p1 };
            if k >= 1 {
                let p2 = 2.0 * x * p1 - p0;
                p0 = p1;
                p1 = p2;
            }
        }
    }
    let rhs = DVector::from_column_slice(q);
    let qr = mat.qr();
    let qtb = qr.q().transpose() * rhs;
    let x = qr.r().solve_upper_triangular(&qtb)?;
    let mut c: Vec<f64> = x.iter().copied().collect();
    c.resize(deg + 1, 0.0);
    Some(c)
}

fn cheb_encode(t: &[f64], q: &[f64], tol: f64) -> Option<Vec<f32>> {
    let n = t.len();
    let mut best: Option<Vec<f32>> = None;
    for deg in 2..=12usize {
        let mut vals = vec![deg as f32];
        let mut a = 0usize;
        let mut ta = 0.0f64;
        // A segment from sample a to b: its f32 values and decoded end, if it meets tol.
        let seg = |a: usize, b: usize, ta: f64| -> Option<(Vec<f32>, f64)> {
            let dur = (t[b] - ta) as f32;
            let tb = ta + f64::from(dur);
            if tb <= ta {
                return None;
            }
            let c = cheb_fit(&t[a..=b], &q[a..=b], ta, tb, deg)?;
            let c32: Vec<f32> = c.iter().map(|&x| x as f32).collect();
            let c64: Vec<f64> = c32.iter().map(|&x| f64::from(x)).collect();
            let e = max_err(t, q, a, b + 1, |x| {
                cheb_eval(&c64, (2.0 * (x - ta) / (tb - ta) - 1.0).clamp(-1.0, 1.0))
            });
            (e <= tol).then(|| {
                let mut v = vec![dur];
                v.extend(c32);
                (v, tb)
            })
        };
        let mut ok = true;
        while a + 1 < n {
            // The first sample of a segment after the first is the previous end.
            let first = if a == 0 { 0 } else { a + 1 };
            if seg(first, a + 1, ta).is_none() {
                ok = false;
                break;
            }
            let b = largest(a + 1, n - 1, |b| seg(first, b, ta).is_some());
            let (v, tb) = seg(first, b, ta).expect("passed");
            vals.extend(v);
            ta = tb;
            a = b;
        }
        if ok && best.as_ref().is_none_or(|b| vals.len() < b.len()) {
            best = Some(vals);
        }
    }
    best
}

fn bspline_basis(f: f64) -> [f64; 4] {
    let (f2, f3) = (f * f, f * f * f);
    let g = 1.0 - f;
    [
        g * g * g / 6.0,
        (3.0 * f3 - 6.0 * f2 + 4.0) / 6.0,
        (-3.0 * f3 + 3.0 * f2 + 3.0 * f + 1.0) / 6.0,
        f3 / 6.0,
    ]
}

fn bspline_eval(h: f64, c: &[f64], t: f64) -> f64 {
    let m = c.len() - 3;
    let u = (t / h).max(0.0);
    let i = (u.floor() as usize).min(m - 1);
    let f = (u - i as f64).min(1.0);
    let b = bspline_basis(f);
    (0..4).map(|k| c[i + k] * b[k]).sum()
}

/// Least-squares uniform cubic B-spline with `m` intervals of `h`: the
/// normal equations are banded (3 off-diagonals) and factored by a banded
/// Cholesky decomposition, with a tiny ridge for knots no sample reaches.
fn bspline_fit(t: &[f64], q: &[f64], h: f64, m: usize) -> Option<Vec<f64>> {
    let n = m + 3;
    // g[i][d] = G[i][i - d], d = 0..=3 (lower band).
    let mut g = vec![[0.0f64; 4]; n];
    let mut r = vec![0.0f64; n];
    for (&tk, &y) in t.iter().zip(q) {
        let u = (tk / h).max(0.0);
        let i = (u.floor() as usize).min(m - 1);
        let b = bspline_basis((u - i as f64).min(1.0));
        for a in 0..4 {
            r[i + a] += b[a] * y;
            for c in 0..=a {
                g[i + a][a - c] += b[a] * b[c];
            }
        }
    }
    let scale = g.iter().map(|x| x[0]).fold(0.0, f64::max).max(1e-300);
    for gi in g.iter_mut() {
        gi[0] += 1e-12 * scale;
    }
    // Banded Cholesky in place: L with the same band.
    for i in 0..n {
        for d in (0..4).rev() {
            if d > i {
                continue;
            }
            let k = i - d;
            let mut s = g[i][d];
            for e in 1..4 {
                if d + e < 4 && e <= k {
                    s -= g[i][d + e] * g[k][e];
                }
            }
            if d == 0 {
                if s <= 0.0 {
                    return None;
                }
                g[i][0] = s.sqrt();
            } else {
                g[i][d] = s / g[k][0];
            }
        }
    }
    // Forward then back substitution.
    for i in 0..n {
        let mut s = r[i];
        for d in 1..4 {
            if d <= i {
                s -= g[i][d] * r[i - d];
            }
        }
        r[i] = s / g[i][0];
    }
    for i in (0..n).rev() {
        let mut s = r[i];
        for d in 1..4 {
            if i + d < n {
                s -= g[i + d][d] * r[i + d];
            }
        }
        r[i] = s / g[i][0];
    }
    Some(r)
}

fn bspline_encode(t: &[f64], q: &[f64], tol: f64) -> Option<Vec<f32>> {
    let total = t[t.len() - 1].max(1e-9);
    let attempt = |m: usize| -> Option<Vec<f32>> {
        let h = (total / m as f64) as f32;
        let h64 = f64::from(h);
        let c = bspline_fit(t, q, h64, m)?;
        let c32: Vec<f32> = c.iter().map(|&x| x as f32).collect();
        let c64: Vec<f64> = c32.iter().map(|&x| f64::from(x)).collect();
        let e = max_err(t, q, 0, t.len(), |x| bspline_eval(h64, &c64, x));
        (e <= tol).then(|| {
            let mut v = vec![h];
            v.extend(c32);
            v
        })
    };
    // The fewest intervals that pass: grow until one passes, then bisect.
    let mut hi = 1usize;
    let limit = t.len().max(2);
    while attempt(hi).is_none() && hi < limit {
        hi = (hi * 2).min(limit);
    }
    let mut lo = hi / 2;
    while hi > lo + 1 {
        let mid = (lo + hi) / 2;
        if attempt(mid).is_some() {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    attempt(hi).or_else(|| attempt(limit))
}

fn decimated_eval(period: f64, y: &[f64], cubic: bool, t: f64) -> f64 {
    let k = y.len();
    if k == 1 {
        return y[0];
    }
    let u = (t / period).max(0.0);
    let i = (u.floor() as usize).min(k - 2);
    let f = (u - i as f64).min(1.0);
    let at = |j: isize| y[j.clamp(0, k as isize - 1) as usize];
    let (p1, p2) = (at(i as isize), at(i as isize + 1));
    if !cubic {
        return p1 + f * (p2 - p1);
    }
    let (p0, p3) = (at(i as isize - 1), at(i as isize + 2));
    let (f2, f3) = (f * f, f * f * f);
    0.5 * (2.0 * p1
        + (p2 - p0) * f
        + (2.0 * p0 - 5.0 * p1 + 4.0 * p2 - p3) * f2
        + (3.0 * p1 - p0 - 3.0 * p2 + p3) * f3)
}

fn decimate_encode(t: &[f64], q: &[f64], tol: f64, cubic: bool) -> Option<Vec<f32>> {
    let n = t.len();
    let dt = if n > 1 {
        t[n - 1] / (n - 1) as f64
    } else {
        1.0
    };
    let attempt = |m: usize| -> Option<Vec<f32>> {
        let period = (m as f64 * dt) as f32;
        let p = f64::from(period);
        // Set-points at multiples of the period (samples every m), the last
        // one at or past the end.
        let count = (n - 1).div_ceil(m) + 1;
        let y32: Vec<f32> = (0..count).map(|i| q[(i * m).min(n - 1)] as f32).collect();
        let y: Vec<f64> = y32.iter().map(|&x| f64::from(x)).collect();
        let e = max_err(t, q, 0, n, |x| decimated_eval(p, &y, cubic, x));
        (e <= tol).then(|| {
            let mut v = vec![period];
            v.extend(y32);
            v
        })
    };
    attempt(1)?;
    let m = largest(1, (n - 1).max(1), |m| attempt(m).is_some());
    attempt(m)
}

// ------------------------------------------------------------------ the paper

/// Content code of the paper's grown atoms in a setup transfer.
pub const SETUP_PAPER_ATOMS: u8 = 1;

/// The paper's method as frames: per joint, every segment's β and α as f32
/// values packed like the baselines (identifier [`ID_PAPER`] `+ joint`, no
/// header); before them, if any atom was grown, one setup transfer
/// ([`mdlg_wire::setup`]: a descriptor with length and CRC-32, then 61-byte
/// chunks) of every grown atom's samples as f32, joint by joint, the way the
/// paper's parser stores Σ_s. Returns `(setup, realtime)`.
pub fn paper_frames(
    pe: &mdlg_core::paper::PaperEncoding,
) -> Result<(Vec<FdFrame>, Vec<FdFrame>), mdlg_wire::FrameError> {
    let bytes: Vec<u8> = pe
        .joints
        .iter()
        .flat_map(|pj| pj.alphabet.iter())
        .filter_map(|a| match a {
            mdlg_core::paper::AtomData::Sampled(v) => Some(v),
            mdlg_core::paper::AtomData::Analytic(_) => None,
        })
        .flat_map(|v| v.iter().flat_map(|&x| (x as f32).to_le_bytes()))
        .collect();
    let mut setup = Vec::new();
    if !bytes.is_empty() {
        mdlg_wire::setup::pack_setup(1, SETUP_PAPER_ATOMS, &bytes, |f| setup.push(f))?;
    }
    let mut realtime = Vec::new();
    for (j, pj) in pe.joints.iter().enumerate() {
        let vals: Vec<f32> = pj
            .segments
            .iter()
            .flat_map(|s| core::iter::once(s.beta as f32).chain(s.alpha.iter().map(|&a| a as f32)))
            .collect();
        let bytes: Vec<u8> = vals.iter().flat_map(|v| v.to_le_bytes()).collect();
        push_frames(&mut realtime, ID_PAPER + j as u16, &bytes, 0xFF);
    }
    Ok((setup, realtime))
}

/// Identifier of the paper method's real-time frames in the `circle`
/// experiment (all joints' segments in one scheduled stream).
pub const ID_PAPER_REALTIME: u16 = 0x182;
/// Numbers per real-time frame (4-byte header + 15 f32 = 64 bytes).
pub const PAPER_REALTIME_NUMBERS: usize = 15;

/// The paper's method framed for real-time transport (the `circle`
/// experiment): every joint's segments in start-time order, each as β then
/// its α as f32, up to 15 numbers per frame on [`ID_PAPER_REALTIME`] behind
/// a 4-byte header (sequence number u16, count u8, 0), so a joint can tell
/// which frames it lacks. Returns each frame with the stream time \[s\] of
/// the segment its first number belongs to (when the frame is needed).
/// [`paper_frames`] is the same numbers framed for a bulk transfer, joint
/// by joint, with no header (`mdlg encode --method paper`).
pub fn paper_realtime_frames(
    pe: &mdlg_core::paper::PaperEncoding,
) -> Result<Vec<(FdFrame, f64)>, mdlg_wire::FrameError> {
    let mut segs: Vec<(f64, Vec<f32>)> = Vec::new();
    for pj in &pe.joints {
        let mut st = 0.0;
        for s in &pj.segments {
            let vals = core::iter::once(s.beta as f32)
                .chain(s.alpha.iter().map(|&a| a as f32))
                .collect();
            segs.push((st, vals));
            st += s.beta * pj.t_s;
        }
    }
    segs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out = Vec::new();
    let mut buf: Vec<f32> = Vec::with_capacity(PAPER_REALTIME_NUMBERS);
    let mut first: Option<f64> = None;
    let flush = |buf: &mut Vec<f32>, first: f64, out: &mut Vec<(FdFrame, f64)>| {
        let mut d = [0u8; 64];
        d[..2].copy_from_slice(&(out.len() as u16).to_le_bytes());
        d[2] = buf.len() as u8;
        for (i, v) in buf.iter().enumerate() {
            d[4 + 4 * i..8 + 4 * i].copy_from_slice(&v.to_le_bytes());
        }
        let f = FdFrame::padded(ID_PAPER_REALTIME, &d[..4 + 4 * buf.len()])?;
        out.push((f, first));
        buf.clear();
        Ok::<(), mdlg_wire::FrameError>(())
    };
    for (st, vals) in &segs {
        for &v in vals {
            let f0 = *first.get_or_insert(*st);
            buf.push(v);
            if buf.len() == PAPER_REALTIME_NUMBERS {
                flush(&mut buf, f0, &mut out)?;
                first = None;
            }
        }
    }
    if !buf.is_empty() {
        flush(&mut buf, first.unwrap_or(0.0), &mut out)?;
    }
    Ok(out)
}

// ------------------------------------------------------------------ comparison

/// One method's figures on one trajectory, measured on its decoded frames.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Figures {
    /// Method name.
    pub method: String,
    /// Numbers sent (coefficients, set-points, record fields).
    pub numbers: u64,
    /// Frames.
    pub frames: u64,
    /// Payload bytes, padding included.
    pub payload_bytes: u64,
    /// Exact wire bits (stuffing over the real bits, FD, bit-rate switch).
    pub wire_bits: u64,
    /// Largest error at any sample of any joint, decoded \[rad\].
    pub max_err_rad: f64,
    /// Why this method could not carry the trajectory (then the counts are 0).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

fn figures(method: &str, frames: &[FdFrame], numbers: u64, err: f64) -> Figures {
    Figures {
        method: method.to_string(),
        numbers,
        frames: frames.len() as u64,
        payload_bytes: crate::tally::FrameTally::of(frames).payload_bytes,
        wire_bits: crate::tally::FrameTally::of(frames).wire_bits_exact,
        max_err_rad: err,
        error: None,
    }
}

fn err_of(traj: &Trajectory, rec: &[Vec<f64>]) -> f64 {
    crate::tally::ErrorStats::between(traj, rec).max()
}

/// MDLg (default encoder, C1; then its fast search, `mdlg-fast`) and every
/// baseline on `traj` at `tol`: each method's frames, decoded back and
/// compared with the input at every sample. A baseline that cannot carry
/// the input gets [`Figures::error`]; an MDLg failure is the error.
pub fn compare(traj: &Trajectory, tol: f64) -> anyhow::Result<Vec<Figures>> {
    use mdlg_core::encoder::{encode as mdlg_encode, play, Effort, EncoderParams};
    let mut out = Vec::new();
    for (name, effort) in [("mdlg", Effort::Best), ("mdlg-fast", Effort::Fast)] {
        let enc = mdlg_encode(
            traj,
            &EncoderParams {
                tol,
                effort,
                ..EncoderParams::default()
            },
        )?;
        let mut frames = Vec::new();
        mdlg_wire::msg::pack_stream(&enc.start, &enc.rows, |f| frames.push(f))?;
        // Decode from the frames alone.
        let mut rd = mdlg_wire::msg::SegmentReader::new();
        let (mut start, mut rows) = (None, Vec::new());
        for f in &frames {
            if let mdlg_wire::msg::Message::Segments(s) = mdlg_wire::msg::decode(f)? {
                rd.read(&s, |st| start = Some(*st), |r| rows.push(*r))?;
            }
        }
        let start = start.ok_or_else(|| anyhow::anyhow!("no start record"))?;
        let rec = play(&start, &rows, traj.times()[0], traj.times());
        let numbers = rows
            .iter()
            .map(|r| r.blocks.iter().map(|b| u64::from(b.n)).sum::<u64>())
            .sum::<u64>()
            + u64::from(start.config.joints);
        out.push(figures(name, &frames, numbers, err_of(traj, &rec)));
    }
    let t0 = traj.times()[0];
    let rel: Vec<f64> = traj.times().iter().map(|t| t - t0).collect();
    for kind in Kind::ALL {
        // A baseline that cannot carry this input (a PVT position out of
        // range, decimated set-points on jittered sample times) is reported,
        // not fatal.
        let run = || -> Result<Figures, BaselineError> {
            let e = encode(kind, traj, tol)?;
            let rec = decode(kind, &e.frames, traj.joints(), &rel)?;
            Ok(figures(
                kind.name(),
                &e.frames,
                e.numbers,
                err_of(traj, &rec),
            ))
        };
        out.push(run().unwrap_or_else(|e| Figures {
            error: Some(e.to_string()),
            ..figures(kind.name(), &[], 0, f64::NAN)
        }));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wave(n: usize) -> Trajectory {
        let t: Vec<f64> = (0..n).map(|k| k as f64 * 1e-3).collect();
        let q = vec![
            t.iter().map(|x| 0.5 * (2.0 * x).sin()).collect(),
            t.iter().map(|x| 0.2 * x * x - 0.1).collect(),
        ];
        Trajectory::new(t, q).unwrap()
    }

    #[test]
    fn paper_realtime_frames_carry_every_number_in_start_time_order() {
        let pe = mdlg_core::paper::encode(&wave(3000), &Default::default()).unwrap();
        let frames = paper_realtime_frames(&pe).unwrap();
        let mut got = Vec::new();
        for (i, (f, _)) in frames.iter().enumerate() {
            let d = f.data();
            assert_eq!(f.id(), ID_PAPER_REALTIME);
            assert_eq!(u16::from_le_bytes([d[0], d[1]]) as usize, i);
            let n = usize::from(d[2]);
            assert!(n <= PAPER_REALTIME_NUMBERS && 4 + 4 * n <= d.len());
            got.extend(
                (0..n).map(|k| f32::from_le_bytes(d[4 + 4 * k..8 + 4 * k].try_into().unwrap())),
            );
        }
        assert_eq!(got.len(), pe.cost_of(|_| true).coefficients_and_beta);
        // The first frame starts at stream time 0 and frames come in order of need.
        assert_eq!(frames[0].1, 0.0);
        assert!(frames.windows(2).all(|w| w[0].1 <= w[1].1));
        // Joint 0's first segment leads: its β, then its α.
        let s0 = &pe.joints[0].segments[0];
        assert_eq!(got[0], s0.beta as f32);
        assert_eq!(
            &got[1..1 + s0.alpha.len()],
            &s0.alpha.iter().map(|&a| a as f32).collect::<Vec<_>>()[..]
        );
    }

    #[test]
    fn every_baseline_meets_tol_on_its_decoded_frames() {
        let tr = wave(2001);
        let rel: Vec<f64> = tr.times().to_vec();
        for tol in [1e-4, 1e-5] {
            for kind in Kind::ALL {
                let e = encode(kind, &tr, tol).unwrap();
                assert!(e.numbers > 0);
                let rec = decode(kind, &e.frames, 2, &rel).unwrap();
                let err = err_of(&tr, &rec);
                assert!(err <= tol, "{} at {tol}: {err}", kind.name());
            }
        }
    }

    #[test]
    fn tighter_tolerance_costs_more() {
        let tr = wave(2001);
        for kind in Kind::ALL {
            let a = encode(kind, &tr, 1e-3).unwrap().numbers;
            let b = encode(kind, &tr, 1e-6).unwrap().numbers;
            assert!(b > a, "{}: {a} vs {b}", kind.name());
        }
    }

    #[test]
    fn values_f32_cannot_hold_are_errors() {
        let t: Vec<f64> = (0..50).map(|k| k as f64 * 1e-3).collect();
        let q = vec![t.iter().map(|x| 1e300 * (1.0 + x)).collect()];
        let tr = Trajectory::new(t, q).unwrap();
        for kind in [
            Kind::Chebyshev,
            Kind::BSpline,
            Kind::DecimatedLinear,
            Kind::DecimatedCubic,
            Kind::Pvt,
        ] {
            assert!(encode(kind, &tr, 1e-4).is_err(), "{}", kind.name());
        }
    }

    #[test]
    fn bspline_fit_reproduces_a_cubic() {
        let t: Vec<f64> = (0..500).map(|k| k as f64 * 1e-3).collect();
        let q: Vec<f64> = t.iter().map(|x| 1.0 + x - 3.0 * x * x * x).collect();
        let h = t[499] / 7.0;
        let c = bspline_fit(&t, &q, h, 7).unwrap();
        for (x, y) in t.iter().zip(&q) {
            assert!((bspline_eval(h, &c, *x) - y).abs() < 1e-9);
        }
    }

    #[test]
    fn corrupt_streams_are_errors_not_panics() {
        let tr = wave(300);
        for kind in Kind::ALL {
            let e = encode(kind, &tr, 1e-4).unwrap();
            // Missing joint 1 frames.
            let only0: Vec<FdFrame> = e
                .frames
                .iter()
                .filter(|f| f.id() == kind.id_base())
                .copied()
                .collect();
            assert!(
                decode(kind, &only0, 2, tr.times()).is_err(),
                "{}",
                kind.name()
            );
            // A frame of garbage.
            let junk = FdFrame::new(kind.id_base(), &[0x7Fu8; 64]).unwrap();
            let _ = decode(kind, &[junk], 1, tr.times());
        }
    }
}
