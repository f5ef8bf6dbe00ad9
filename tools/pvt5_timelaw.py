#!/usr/bin/env python3
"""Cross-check for the README's 108-byte analysis of PVT5 (numpy, scipy).

Finds PVT5's shared time law from the joint samples alone: a trapezoidal
path velocity s(t) (constant acceleration, cruise, constant braking; knots
ta, t1, t2, tb) fitted by variable projection, with every moving joint a
Chebyshev polynomial of degree 14 in s over the whole lap. Then estimates
the bits of one block per joint (Legendre coefficients quantised with the
stream's unit Q or Q/2^s, signed exp-Golomb with the best order, error
checked on the quantised polynomial at every sample).

    python3 tools/pvt5_timelaw.py
"""
import pathlib

import numpy as np
from numpy.polynomial import chebyshev as C
from numpy.polynomial import legendre as L
from scipy.optimize import least_squares

ROOT = pathlib.Path(__file__).resolve().parent.parent
d = np.loadtxt(ROOT / "assets/paper/PVT5.csv", delimiter=",", skiprows=1)
t, q = d[:, 0], d[:, 1:]
T, TOL = t[-1], 6.98e-5
Q = 2.0 ** np.floor(np.log2(TOL))
moving = [j for j in range(q.shape[1]) if np.ptp(q[:, j]) > TOL]


def trapezoid(p, t):
    ta, t1, t2, tb = p
    v = 1 / ((t1 - ta) / 2 + (t2 - t1) + (tb - t2) / 2)
    a, b = v / (t1 - ta), v / (tb - t2)
    tt = np.clip(t, ta, tb)
    return np.where(
        tt < t1,
        a * (tt - ta) ** 2 / 2,
        np.where(tt < t2, a * (t1 - ta) ** 2 / 2 + v * (tt - t1), 1 - b * (tb - tt) ** 2 / 2),
    )


def residuals(p, deg=14):
    u = 2 * trapezoid(p, t) - 1
    return np.concatenate([C.chebval(u, C.chebfit(u, q[:, j], deg)) - q[:, j] for j in moving])


# A coarse grid over (t1, t2) with ta = 0, tb = T, then all four knots.
grid = min(
    ((np.abs(residuals((0, a, b, T))).max(), (0, a, b, T))
     for a in np.linspace(0.5, 6, 12) for b in np.linspace(T - 6, T - 0.5, 12) if b > a),
    key=lambda x: x[0],
)
fit = least_squares(residuals, grid[1])
print("moving joints", [j + 1 for j in moving])
print("knots ta t1 t2 tb [s]:", np.round(fit.x, 3))
print("worst residual, degree 14 in s [rad]: %.2e" % np.abs(fit.fun).max())
for deg in (12, 13, 14, 16):
    print("  degree %d: %.2e" % (deg, np.abs(residuals(fit.x, deg)).max()))


def eg_bits(z, k):
    u = 2 * z if z >= 0 else -2 * z - 1
    y = u + (1 << k)
    return 2 * int(np.floor(np.log2(y))) - k + 1


u = 2 * trapezoid(fit.x, t) - 1
total = 0
for j in moving:
    best = None
    for deg in range(10, 16):
        c = L.legfit(u, q[:, j], deg)
        for s in range(4):
            step = Q / 2**s
            z = np.round(c / step).astype(int)
            if np.abs(L.legval(u, z * step) - q[:, j]).max() <= TOL:
                bits = min(sum(eg_bits(int(x), k) for x in z) for k in range(16))
                if best is None or bits < best[0]:
                    best = (bits, deg)
                break
    print("joint %d: degree %d, %d coefficient bits" % (j + 1, best[1], best[0]))
    total += best[0]
print("coefficient bits, one block per joint:", total)
