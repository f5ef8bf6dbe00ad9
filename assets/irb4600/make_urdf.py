#!/usr/bin/env python3
"""Writes irb4600_40_255.urdf and irb4600_60_205.urdf from the numbers in
README.md (kinematics: ABB product specification as carried by ROS-Industrial;
masses and inertias: the project's estimates). Run from this folder."""
import math

def box_inertia(m, x, y, z):
    return (m * (y * y + z * z) / 12, m * (x * x + z * z) / 12, m * (x * x + y * y) / 12)

LIMITS = [  # lower, upper [deg], speed [deg/s], effort [N m] (estimated peak torques)
    (-180, 180, 175, 2500), (-90, 150, 175, 4000), (-180, 75, 175, 2000),
    (-400, 400, 250, 600), (-125, 120, 250, 600), (-400, 400, 360, 300)]
AXES = ["0 0 1", "0 1 0", "0 1 0", "1 0 0", "0 1 0", "1 0 0"]

def variant(name, c2, c3, m2, m4):
    # link: (mass, com xyz, box size xyz, visual box centre)
    links = {
        "base_link": (110.0, (-0.05, 0, 0.20), (0.60, 0.60, 0.40)),
        "link_1": (135.0, (0.06, 0, 0.0), (0.50, 0.50, 0.50)),
        "link_2": (m2, (0, 0, 0.41 * c2), (0.20, 0.25, c2 + 0.2)),
        "link_3": (75.0, (0.10, 0, 0.10), (0.50, 0.30, 0.35)),
        "link_4": (m4, (0.43 * c3, 0, 0), (c3 - 0.1, 0.20, 0.20)),
        "link_5": (12.0, (0.05, 0, 0), (0.15, 0.12, 0.12)),
        "link_6": (3.0, (0.02, 0, 0), (0.04, 0.10, 0.10)),
    }
    origins = ["0 0 0.495", "0.175 0 0", f"0 0 {c2:.3f}", "0 0 0.175", f"{c3:.3f} 0 0", "0.135 0 0"]
    out = ['<?xml version="1.0"?>',
           f'<!-- ABB IRB 4600-{name}: written by make_urdf.py from assets/irb4600/README.md.',
           '     Joint origins, axes, limits and speeds: ABB product specification (via ROS-Industrial',
           '     abb_irb4600_support). MASSES, CENTRES OF MASS AND INERTIAS ARE ESTIMATES (no public',
           '     per-link data exists): boxes of the stated size and mass. EFFORT LIMITS ARE ESTIMATES',
           '     too: peak torques that hold the estimated arm with 40 kg at full reach. -->',
           f'<robot name="abb_irb4600_{name.replace("/", "_").replace(".", "")}">']
    for ln, (m, com, size) in links.items():
        ix, iy, iz = box_inertia(m, *size)
        cx, cy, cz = com
        out += [f'  <link name="{ln}">',
                '    <inertial>',
                f'      <origin xyz="{cx:.4f} {cy:.4f} {cz:.4f}" rpy="0 0 0"/>',
                f'      <mass value="{m:.1f}"/>',
                f'      <inertia ixx="{ix:.4f}" ixy="0" ixz="0" iyy="{iy:.4f}" iyz="0" izz="{iz:.4f}"/>',
                '    </inertial>']
        for tag in ("visual", "collision"):
            out += [f'    <{tag}>',
                    f'      <origin xyz="{cx:.4f} {cy:.4f} {cz:.4f}" rpy="0 0 0"/>',
                    f'      <geometry><box size="{size[0]:.3f} {size[1]:.3f} {size[2]:.3f}"/></geometry>',
                    f'    </{tag}>']
        out.append('  </link>')
    out += ['  <link name="flange"/>', '  <link name="tool0"/>']
    names = list(links)
    for j in range(6):
        lo, hi, sp, eff = LIMITS[j]
        out += [f'  <joint name="joint_{j + 1}" type="revolute">',
                f'    <parent link="{names[j]}"/>',
                f'    <child link="{names[j + 1]}"/>',
                f'    <origin xyz="{origins[j]}" rpy="0 0 0"/>',
                f'    <axis xyz="{AXES[j]}"/>',
                f'    <limit lower="{math.radians(lo):.6f}" upper="{math.radians(hi):.6f}" '
                f'effort="{eff}" velocity="{math.radians(sp):.6f}"/>',
                '  </joint>']
    out += ['  <joint name="joint_6-flange" type="fixed">',
            '    <parent link="link_6"/>', '    <child link="flange"/>',
            '    <origin xyz="0 0 0" rpy="0 0 0"/>', '  </joint>',
            '  <joint name="link_6-tool0" type="fixed">',
            '    <parent link="flange"/>', '    <child link="tool0"/>',
            f'    <origin xyz="0 0 0" rpy="0 {math.pi / 2:.9f} 0"/>', '  </joint>',
            '</robot>', '']
    return "\n".join(out)

open("irb4600_40_255.urdf", "w").write(variant("40/2.55", 1.095, 1.270, 65.0, 35.0))
open("irb4600_60_205.urdf", "w").write(variant("60/2.05", 0.900, 0.960, 60.0, 30.0))
