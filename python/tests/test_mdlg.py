"""The mdlg Python package: round trips within the tolerance on generated
and paper data, float32 input, decoding at arbitrary times, the error
cases, and byte-identity with the `mdlg encode` command line."""

import os
import pathlib
import shutil
import subprocess

import numpy as np
import pytest

import mdlg

ROOT = pathlib.Path(__file__).resolve().parents[2]


def smooth(n=2000, joints=3, dt=1e-3):
    t = np.arange(n) * dt
    q = np.stack(
        [0.4 * (j + 1) * np.sin((1.5 + 0.7 * j) * t) + 0.1 * j for j in range(joints)], axis=1
    )
    return t, q


def paper_pvt5():
    data = np.loadtxt(ROOT / "assets" / "paper" / "PVT5.csv", delimiter=",", skiprows=1)
    return data[:, 0], data[:, 1:]


@pytest.mark.parametrize("tol", [1e-4, 1e-5, 1e-6])
def test_round_trip_within_tol_on_generated_data(tol):
    t, q = smooth()
    s = mdlg.encode(t, q, tol)
    r = mdlg.decode(s, t - t[0])
    assert r.shape == q.shape
    assert np.abs(r - q).max() <= tol
    assert s.stats["max_abs_err_rad"] == pytest.approx(np.abs(r - q).max(), rel=0, abs=0)


@pytest.mark.parametrize("effort", ["best", "fast"])
def test_round_trip_within_tol_on_the_papers_data(effort):
    t, q = paper_pvt5()
    tol = 6.98e-5  # 0.004 degrees
    s = mdlg.encode(t, q, tol, effort=effort)
    r = mdlg.decode(s.frames, t - t[0])
    assert np.abs(r - q).max() <= tol
    st = s.stats
    assert st["joints"] == 6 and st["samples"] == len(t)
    assert st["realtime"]["frames"] == len(s.frames)
    assert st["realtime"]["payload_bytes"] == sum(len(b) for _, b in s.frames)
    assert st["realtime"]["wire_bits_exact"] <= st["realtime"]["wire_bits_worst"]


def test_float32_input_is_taken():
    t, q = smooth(joints=2)
    s = mdlg.encode(t.astype(np.float32), q.astype(np.float32), 1e-4)
    r = mdlg.decode(s, (t.astype(np.float32) - np.float32(t[0])).astype(np.float64))
    assert np.abs(r - q.astype(np.float32).astype(np.float64)).max() <= 1e-4


def test_decode_at_arbitrary_times_in_any_order():
    t, q = smooth(n=1500, joints=2)
    s = mdlg.encode(t, q, 1e-5)
    at = np.array([1.2345, 0.0, 0.77777, 1.4990, 0.5])
    r = mdlg.decode(s, at)
    ref = mdlg.decode(s, np.sort(at))
    for i, x in enumerate(at):
        k = int(np.searchsorted(np.sort(at), x))
        assert np.array_equal(r[i], ref[k])
    # Between samples the reference stays near the sampled curve.
    exact = np.stack([0.4 * (j + 1) * np.sin((1.5 + 0.7 * j) * at) + 0.1 * j for j in range(2)], axis=1)
    assert np.abs(r - exact).max() < 1e-4
    # After the end each joint holds its end state.
    late = mdlg.decode(s, np.array([t[-1] - t[0], 10.0, 100.0]))
    assert np.array_equal(late[1], late[2])


def test_candump_round_trip(tmp_path):
    t, q = smooth(joints=2)
    s = mdlg.encode(t, q, 1e-5)
    path = tmp_path / "x.log"
    s.to_candump(path)
    frames = mdlg.read_candump(path)
    assert [(i, b) for _, i, b in frames] == s.frames
    assert [ts for ts, _, _ in frames] == [1000 * k for k in range(len(frames))]
    assert np.array_equal(mdlg.decode(str(path), t), mdlg.decode(s, t))


def test_bad_input_raises_and_never_crashes():
    t, q = smooth(n=100, joints=2)
    with pytest.raises(ValueError, match="rows"):
        mdlg.encode(t[:-1], q, 1e-4)
    bad = q.copy()
    bad[10, 1] = np.nan
    with pytest.raises(ValueError):
        mdlg.encode(t, bad, 1e-4)
    back = t.copy()
    back[50] = back[49]
    with pytest.raises(ValueError):
        mdlg.encode(back, q, 1e-4)
    with pytest.raises(ValueError, match="tolerance"):
        mdlg.encode(t, q, -1.0)
    with pytest.raises(ValueError, match="continuity"):
        mdlg.encode(t, q, 1e-4, continuity="c7")
    with pytest.raises(ValueError, match="effort"):
        mdlg.encode(t, q, 1e-4, effort="hard")
    with pytest.raises(TypeError):
        mdlg.encode(object(), q, 1e-4)
    with pytest.raises(TypeError):
        mdlg.decode(42, t)
    with pytest.raises(ValueError):
        mdlg.decode([(0x100, b"\xff" * 64)], t)
    with pytest.raises(ValueError):
        mdlg.decode([(0x100, b"\x00" * 9)], t)
    with pytest.raises(ValueError):
        mdlg.decode(mdlg.encode(t, q, 1e-4), np.array([0.0, np.inf]))
    with pytest.raises(ValueError):
        mdlg.read_candump("/nonexistent/frames.log")


def cli():
    for profile in ("release", "debug"):
        exe = ROOT / "target" / profile / "mdlg"
        if exe.exists():
            return exe
    return shutil.which("mdlg")


@pytest.mark.skipif(cli() is None, reason="no mdlg binary built (cargo build --bin mdlg)")
@pytest.mark.parametrize("tol,effort", [(1e-4, "best"), (1e-5, "fast")])
def test_candump_is_byte_identical_to_the_command_line(tmp_path, tol, effort):
    exe = cli()
    csv = tmp_path / "ptp.csv"
    subprocess.run([exe, "gen", "ptp", "--seed", "2", "--duration", "3", "-o", csv], check=True)
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    ours = tmp_path / "py.log"
    theirs = tmp_path / "cli.log"
    mdlg.encode(data[:, 0], data[:, 1:], tol, effort=effort).to_candump(ours)
    subprocess.run(
        [exe, "encode", csv, "--tol", str(tol), "--effort", effort, "-o", theirs],
        check=True,
        capture_output=True,
    )
    assert ours.read_bytes() == theirs.read_bytes()


def test_compare_measures_every_method_on_its_decoded_frames():
    t, q = smooth(n=3000, joints=2)
    rows = mdlg.compare(t, q, [1e-4, 1e-5])
    methods = {r["method"] for r in rows}
    assert {"mdlg", "mdlg-fast", "pvt", "chebyshev-f32", "bspline-f32"} <= methods
    assert {r["tol"] for r in rows} == {1e-4, 1e-5}
    for r in rows:
        if "error" in r:
            assert r["wire_bits"] == 0
            continue
        assert r["max_err_rad"] <= r["tol"] * (1 + 1e-9), r
        assert r["frames"] > 0 and r["wire_bits"] > r["payload_bytes"] * 8
    # MDLg's row is what mdlg.encode measures for the same input.
    enc = mdlg.encode(t, q, 1e-5)
    row = next(r for r in rows if r["method"] == "mdlg" and r["tol"] == 1e-5)
    assert row["wire_bits"] == enc.stats["realtime"]["wire_bits_exact"]
    with pytest.raises(ValueError):
        mdlg.compare(t, q, [-1.0])
    with pytest.raises(ValueError):
        mdlg.compare(t[:-1], q, [1e-4])


@pytest.mark.skipif(cli() is None, reason="no mdlg binary built (cargo build --bin mdlg)")
def test_a_ros2_bag_encodes_and_decodes_within_tol(tmp_path):
    """The committed fixture bag through the command line, read back here
    with mcap-ros2-support where it is installed (the Rust tests read it
    without it)."""
    reader = pytest.importorskip("mcap_ros2.reader")
    exe = cli()
    bag = ROOT / "assets" / "bags" / "ruckig_arm.mcap"
    log, out = tmp_path / "f.log", tmp_path / "out.mcap"
    subprocess.run([exe, "encode", bag, "--topic", "/joint_states", "--tol", "1e-5", "-o", log], check=True, capture_output=True)
    subprocess.run([exe, "decode", log, "--at", bag, "--topic", "/joint_states", "--mcap", out], check=True, capture_output=True)

    def states(path, topic):
        msgs = []
        for m in reader.read_ros2_messages(str(path), topics=[topic]):
            names = list(m.ros_msg.name)
            if "joint_1" not in names:
                continue
            pos = dict(zip(names, m.ros_msg.position))
            stamp = m.ros_msg.header.stamp.sec * 10**9 + m.ros_msg.header.stamp.nanosec
            msgs.append((stamp, [pos[f"joint_{i}"] for i in range(1, 7)]))
        return msgs

    a, b = states(bag, "/joint_states"), states(out, "/joint_states")
    assert len(a) == len(b) == 844
    assert all(x[0] == y[0] for x, y in zip(a, b))
    err = max(abs(u - v) for x, y in zip(a, b) for u, v in zip(x[1], y[1]))
    assert 1e-7 < err <= 1e-5
