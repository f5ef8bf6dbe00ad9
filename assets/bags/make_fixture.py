"""Writes assets/bags/ruckig_arm.mcap: a small ROS 2 bag as rosbag2 records it
(MCAP, CDR, zstd-compressed chunks) of a six-joint arm following three
time-synchronised jerk-limited moves planned by Ruckig.

Topics:
- /joint_states (sensor_msgs/msg/JointState): the arm at 250 Hz, header
  stamps from an epoch start with +-0.1 ms jitter (a real broadcaster's
  timer), every 40th message listing the joints in reverse order, and a
  gripper's own JointState messages (one joint, "gripper_finger") between
  the arm's, as a second publisher on the same topic would send them.
- /arm_controller/joint_trajectory (trajectory_msgs/msg/JointTrajectory):
  the same motion as one planned trajectory, a point every 10 ms, header
  stamp zero ("start now").

Needs `pip install ruckig==0.19.4 mcap==1.6.0 mcap-ros2-support==0.6.0
zstandard==0.26.0` (the versions that wrote the committed file: the writer
stamps its version into it); no ROS install.
Run from the repository's root: python3 assets/bags/make_fixture.py
"""

import math
import pathlib
import random

from mcap_ros2.writer import Writer
from ruckig import InputParameter, Result, Ruckig, Synchronization, Trajectory

SCHEMAS = pathlib.Path(__file__).parent / "schemas"
# The ros2msg definitions (each with its dependencies, as rosbag2 stores
# them); src/bag.rs writes JointState with the same file.
JOINT_STATE = (SCHEMAS / "sensor_msgs-msg-JointState.msg").read_text()
JOINT_TRAJECTORY = (SCHEMAS / "trajectory_msgs-msg-JointTrajectory.msg").read_text()

NAMES = [f"joint_{i}" for i in range(1, 7)]
T0_NS = 1_765_000_000 * 1_000_000_000  # an epoch start (December 2025)


def moves():
    """Three Ruckig moves, time-synchronised, from rest to rest."""
    waypoints = [
        [0.0, -0.3, 0.4, 0.0, 0.5, 0.0],
        [0.8, 0.2, -0.2, 0.6, -0.3, 1.2],
        [-0.4, 0.5, 0.3, -0.5, 0.4, -0.6],
        [0.1, -0.1, 0.1, 0.2, 0.0, 0.3],
    ]
    out = []
    for a, b in zip(waypoints, waypoints[1:]):
        inp = InputParameter(6)
        inp.current_position = a
        inp.target_position = b
        inp.max_velocity = [1.5, 1.2, 1.6, 2.0, 2.0, 2.5]
        inp.max_acceleration = [4.0, 3.0, 4.0, 6.0, 6.0, 8.0]
        inp.max_jerk = [30.0, 25.0, 30.0, 50.0, 50.0, 60.0]
        inp.synchronization = Synchronization.Time
        traj = Trajectory(6)
        assert Ruckig(6).calculate(inp, traj) in (Result.Working, Result.Finished)
        out.append(traj)
    return out


def at(trajs, t):
    """Positions at time t [s] of the moves played back to back."""
    for tr in trajs:
        if t <= tr.duration:
            return tr.at_time(t)[0]
        t -= tr.duration
    return trajs[-1].at_time(trajs[-1].duration)[0]


def stamp(ns):
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def main():
    trajs = moves()
    total = sum(tr.duration for tr in trajs)
    rng = random.Random(7)
    with open("assets/bags/ruckig_arm.mcap", "wb") as f:
        w = Writer(f)
        js = w.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE)
        jt = w.register_msgdef("trajectory_msgs/msg/JointTrajectory", JOINT_TRAJECTORY)
        points = []
        for k in range(int(total / 0.01) + 1):
            t = k * 0.01
            points.append(
                {
                    "positions": list(at(trajs, t)),
                    "velocities": [],
                    "accelerations": [],
                    "effort": [],
                    "time_from_start": stamp(round(t * 1e9)),
                }
            )
        w.write_message(
            "/arm_controller/joint_trajectory",
            jt,
            {"header": {"stamp": stamp(0), "frame_id": ""}, "joint_names": NAMES, "points": points},
            log_time=T0_NS,
            publish_time=T0_NS,
        )
        n = int(total / 0.004) + 1
        for k in range(n):
            ideal = k * 4_000_000
            ns = T0_NS + ideal + (rng.randint(-100_000, 100_000) if 0 < k < n - 1 else 0)
            q = at(trajs, (ns - T0_NS) * 1e-9)
            names, pos = NAMES, list(q)
            if k % 40 == 20:
                names, pos = names[::-1], pos[::-1]
            msg = {
                "header": {"stamp": stamp(ns), "frame_id": ""},
                "name": names,
                "position": pos,
                "velocity": [],
                "effort": [],
            }
            w.write_message("/joint_states", js, msg, log_time=ns, publish_time=ns, sequence=k)
            if k % 25 == 12:
                g = ns + 1_000_000
                grip = {
                    "header": {"stamp": stamp(g), "frame_id": ""},
                    "name": ["gripper_finger"],
                    "position": [0.01 + 0.005 * math.sin(k / 50)],
                    "velocity": [],
                    "effort": [],
                }
                w.write_message("/joint_states", js, grip, log_time=g, publish_time=g)
        w.finish()
    print(f"assets/bags/ruckig_arm.mcap: {n} arm states over {total:.3f} s, {len(points)} trajectory points")


if __name__ == "__main__":
    main()
