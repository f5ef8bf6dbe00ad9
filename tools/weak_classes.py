#!/usr/bin/env python3
"""Writes the trajectory classes issue 17 names as weak, as real planners
emit them, into assets/weak/ (1 ms samples, six joints, `t,q1..q6` CSV):

- ruckig_scurve_{1,2,3}.csv: Ruckig (jerk-limited, `Synchronization.Time`)
  moves through four seeded waypoints with rests of 0.2–0.6 s between them;
  each joint is piecewise cubic in time with up to seven phases per move,
  and the joints' phase switches differ.
- ruckig_flyby_{1,2}.csv: Ruckig with `Synchronization.Phase` through five
  seeded waypoints passed at seeded velocities, at rest only at the end.
- toppra_path_{1,2,3}.csv: TOPP-RA time-optimal time laws along cubic
  splines through five seeded waypoints (velocity and acceleration limits
  per joint), sampled at 1 ms.
- sines_{1,2,3}.csv: smooth motion without phase structure: each joint a
  sum of three sinusoids of one lap (4–8 s) and its harmonics, seeded.

    pip install ruckig==0.19.4 toppra==0.6.10 numpy
    python3 tools/weak_classes.py
    mdlg compare assets/weak/*.csv

Deterministic for the pinned versions (seeded numpy generators).
"""
import pathlib

import numpy as np
import ruckig
import toppra as ta
import toppra.algorithm as algo
import toppra.constraint as constraint

ROOT = pathlib.Path(__file__).resolve().parent.parent
OUT = ROOT / "assets" / "weak"
DT = 1e-3
HOME = np.array([0.0, -0.5, 1.0, 0.0, 1.0, 0.0])


def write(name, t, q):
    OUT.mkdir(parents=True, exist_ok=True)
    cols = ["t"] + [f"q{j + 1}" for j in range(q.shape[1])]
    data = np.column_stack([t, q])
    np.savetxt(OUT / name, data, delimiter=",", header=",".join(cols), comments="", fmt="%.12g")


def ruckig_planner(rng, sync, vmax, amax, jmax):
    """A six-joint Ruckig generator at HOME with seeded limits (drawn in
    this order: velocity, acceleration, jerk)."""
    otg = ruckig.Ruckig(6, DT)
    inp, out = ruckig.InputParameter(6), ruckig.OutputParameter(6)
    inp.synchronization = sync
    inp.current_position = list(HOME)
    inp.max_velocity = list(rng.uniform(*vmax, 6))
    inp.max_acceleration = list(rng.uniform(*amax, 6))
    inp.max_jerk = list(rng.uniform(*jmax, 6))
    return otg, inp, out


def ruckig_move(otg, inp, out, q):
    """Plays one move to the input's target, appending each sample to q."""
    res = ruckig.Result.Working
    while res == ruckig.Result.Working:
        res = otg.update(inp, out)
        q.append(list(out.new_position))
        out.pass_to_input(inp)


def ruckig_scurve(seed):
    rng = np.random.default_rng(seed)
    otg, inp, out = ruckig_planner(
        rng, ruckig.Synchronization.Time, (1.5, 2.5), (4.0, 8.0), (40.0, 80.0)
    )
    q = [list(HOME)]
    for _ in range(4):
        inp.target_position = list(HOME + rng.uniform(-1.0, 1.0, 6))
        inp.target_velocity = [0.0] * 6
        ruckig_move(otg, inp, out, q)
        # A rest at the waypoint.
        q.extend([list(inp.current_position)] * int(rng.uniform(200, 600)))
    q = np.array(q)
    return np.arange(len(q)) * DT, q


def ruckig_flyby(seed):
    """Ruckig with `Synchronization.Phase` through five waypoints passed at
    speed (seeded target velocities), a rest only at the end: no standstill
    between moves, and each joint's phases keep their own lengths."""
    rng = np.random.default_rng(200 + seed)
    otg, inp, out = ruckig_planner(
        rng, ruckig.Synchronization.Phase, (1.0, 2.0), (3.0, 6.0), (30.0, 90.0)
    )
    q = [list(HOME)]
    for w in range(5):
        inp.target_position = list(HOME + rng.uniform(-1.0, 1.0, 6))
        inp.target_velocity = list(rng.uniform(-0.4, 0.4, 6)) if w < 4 else [0.0] * 6
        ruckig_move(otg, inp, out, q)
    q.extend([list(inp.current_position)] * 300)
    q = np.array(q)
    return np.arange(len(q)) * DT, q


def toppra_path(seed):
    rng = np.random.default_rng(100 + seed)
    way = HOME + np.cumsum(rng.uniform(-0.6, 0.6, (5, 6)), axis=0)
    path = ta.SplineInterpolator(np.linspace(0.0, 1.0, len(way)), way)
    vlim = np.column_stack([-rng.uniform(1.5, 2.5, 6), rng.uniform(1.5, 2.5, 6)])
    alim = np.column_stack([-rng.uniform(4.0, 8.0, 6), rng.uniform(4.0, 8.0, 6)])
    inst = algo.TOPPRA(
        [constraint.JointVelocityConstraint(vlim), constraint.JointAccelerationConstraint(alim)],
        path,
        parametrizer="ParametrizeConstAccel",
    )
    traj = inst.compute_trajectory()
    t = np.arange(0.0, traj.duration, DT)
    return t, traj(t)


def sines(seed):
    rng = np.random.default_rng(200 + seed)
    lap = rng.uniform(4.0, 8.0)
    t = np.arange(0.0, lap, DT)
    w = 2 * np.pi / lap
    q = np.empty((len(t), 6))
    for j in range(6):
        amp = rng.uniform(0.05, 0.6, 3) / np.arange(1, 4)
        ph = rng.uniform(0, 2 * np.pi, 3)
        q[:, j] = HOME[j] + sum(a * np.sin((k + 1) * w * t + p) for k, (a, p) in enumerate(zip(amp, ph)))
    return t, q


for s in (1, 2, 3):
    write(f"ruckig_scurve_{s}.csv", *ruckig_scurve(s))
    write(f"toppra_path_{s}.csv", *toppra_path(s))
    write(f"sines_{s}.csv", *sines(s))
for s in (1, 2):
    write(f"ruckig_flyby_{s}.csv", *ruckig_flyby(s))
print("wrote", sorted(p.name for p in OUT.glob("*.csv")))
