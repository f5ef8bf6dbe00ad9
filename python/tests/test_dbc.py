"""docs/mdlg.dbc against real traffic: a `circle` run's frames.log decoded
with cantools, every fixed-layout frame checked against what the protocol
says it carries."""

import pathlib
import subprocess

import pytest

cantools = pytest.importorskip("cantools")

ROOT = pathlib.Path(__file__).resolve().parents[2]
CIRCLE = next(
    (p for p in (ROOT / "target" / "release" / "circle", ROOT / "target" / "debug" / "circle") if p.exists()),
    None,
)


def frames(path):
    for line in path.read_text().splitlines():
        stamp, _, frame = line.split()
        ident, payload = frame.split("##")
        yield float(stamp.strip("()")), int(ident, 16), bytes.fromhex(payload[1:])


@pytest.mark.skipif(CIRCLE is None, reason="no circle binary built (cargo build --bin circle)")
def test_a_circle_runs_fixed_layout_frames_decode_with_the_dbc(tmp_path):
    db = cantools.database.load_file(ROOT / "docs" / "mdlg.dbc")
    subprocess.run([CIRCLE, "--method", "mdlg", "--out", tmp_path], check=True, capture_output=True)
    seen = {"control": [], "sync": [], "status": 0, "started": 0, "ended": 0}
    for t, ident, data in frames(tmp_path / "frames.log"):
        if ident == 0x100:
            continue  # segment frames are a bit stream (mdlg decode)
        msg = db.decode_message(ident, data, decode_choices=False)
        if ident == 0x010:
            assert msg["reserved"] == 0 and 1 <= msg["cmd"] <= 4
            seen["control"].append(msg["cmd"])
        elif ident == 0x020:
            # The master stamps the frame's delivery: within a frame time
            # of the log's instant.
            assert abs(msg["time_ns"] - t * 1e9) < 1e6
            seen["sync"].append((msg["seq"], msg["time_ns"]))
        elif 0x200 <= ident < 0x210:
            assert msg["joint"] == ident - 0x200
            assert msg["fault"] == 0
            assert abs(msg["position"]) < 6.3
            assert abs(msg["following_error"]) < 0.01
            seen["status"] += 1
            seen["started"] += msg["started"]
            # A joint holds End only once it holds Start.
            assert msg["ended"] <= msg["started"]
            seen["ended"] += msg["ended"]
    assert 1 in seen["control"] and 4 in seen["control"], "a start and an end"
    seqs = [s for s, _ in seen["sync"]]
    assert all((b - a) % 256 == 1 for a, b in zip(seqs, seqs[1:]))
    times = [t for _, t in seen["sync"]]
    assert all(b > a for a, b in zip(times, times[1:]))
    assert seen["status"] > 100
    # The joints acknowledge Start and End in their status (the master's
    # refreshes stop when all do).
    assert 0 < seen["ended"] < seen["started"] < seen["status"]


def test_the_dbc_names_every_fixed_layout_message():
    db = cantools.database.load_file(ROOT / "docs" / "mdlg.dbc")
    ids = {m.frame_id for m in db.messages}
    assert {0x000, 0x010, 0x020, 0x080} | {0x200 + j for j in range(16)} == ids
    assert all(m.is_fd for m in db.messages)
    ctrl = db.get_message_by_frame_id(0x010)
    assert ctrl.decode(ctrl.encode({"cmd": 1, "reserved": 0, "at_us": 123456})) == {
        "cmd": "start",
        "reserved": 0,
        "at_us": 123456,
    }
