"""Plans a jerk-limited six-joint move with Ruckig and sends it through MDLg:
the frames, their bits, and the error after decoding.

    pip install ruckig && python python/examples/ruckig_to_mdlg.py

Exits cleanly (status 0, a message) where ruckig is not installed.
"""

import sys

import numpy as np

import mdlg

try:
    from ruckig import InputParameter, OutputParameter, Result, Ruckig
except ImportError:
    print("ruckig is not installed (pip install ruckig): nothing to plan")
    sys.exit(0)

DT = 1e-3
otg = Ruckig(6, DT)
inp, out = InputParameter(6), OutputParameter(6)
inp.current_position = [0.0, -0.5, 1.0, 0.0, 1.0, 0.0]
inp.target_position = [1.2, 0.3, 0.2, -0.8, 0.4, 1.5]
inp.max_velocity = [2.0] * 6
inp.max_acceleration = [6.0] * 6
inp.max_jerk = [60.0] * 6

t, q = [0.0], [list(inp.current_position)]
res = Result.Working
while res == Result.Working:
    res = otg.update(inp, out)
    t.append(out.time)
    q.append(list(out.new_position))
    out.pass_to_input(inp)

t, q = np.array(t), np.array(q)
tol = 1e-5
s = mdlg.encode(t, q, tol)
err = np.abs(mdlg.decode(s, t - t[0]) - q).max()
rt = s.stats["realtime"]
print(f"{len(t)} samples x 6 joints over {t[-1]:.3f} s: {rt['frames']} frames, "
      f"{rt['payload_bytes']} payload bytes, {rt['wire_bits_exact']} wire bits; "
      f"max error {err:.2e} rad (tol {tol:g})")
assert err <= tol
