"""Writes ``panda.sdf`` (next to this script) from the published Franka Panda parameters.

Our own SDFormat description of a Franka Emika Panda with a simple primitive hand. The numbers
(joint origins, axes, limits, masses, inertias and Franka's collision capsules) are the published
values of Franka's `franka_description` (no file of it is copied; docs/models.md); the geometry is
drawn with primitives only (no meshes).

Run ``python models/panda/make_panda_sdf.py`` after changing anything here; the generated
``panda.sdf`` is committed so that loading the model needs nothing but Drake.

Frames besides the links:
- ``panda_ee`` is a massless *body* welded to ``panda_hand`` at the flange (``panda_link8``)
  + 0.1034 m along its own z, with NO rotation (the paper's control frame). Being a separate body
  behind the fixed joint ``panda_ee_joint`` makes that joint's reaction force exactly the force
  of anything welded to the end effector (e.g. the tray's weld constraint).
- The hand is mounted with the real hand's -45 deg yaw; its fingers are welded open.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pmaf_drake import robot

PI_2 = math.pi / 2

# name, parent, child, xyz, rpy (the URDF chain; it equals the modified-DH table of pmaf_drake.robot,
# tests/test_kinematics_vs_drake.py); the limits are pmaf_drake.robot's
_ORIGINS = [
    ("panda_joint1", "panda_link0", "panda_link1", (0, 0, 0.333), (0, 0, 0)),
    ("panda_joint2", "panda_link1", "panda_link2", (0, 0, 0), (-PI_2, 0, 0)),
    ("panda_joint3", "panda_link2", "panda_link3", (0, -0.316, 0), (PI_2, 0, 0)),
    ("panda_joint4", "panda_link3", "panda_link4", (0.0825, 0, 0), (PI_2, 0, 0)),
    ("panda_joint5", "panda_link4", "panda_link5", (-0.0825, 0.384, 0), (-PI_2, 0, 0)),
    ("panda_joint6", "panda_link5", "panda_link6", (0, 0, 0), (PI_2, 0, 0)),
    ("panda_joint7", "panda_link6", "panda_link7", (0.088, 0, 0), (PI_2, 0, 0)),
]
JOINTS = [(*o, (float(lo), float(hi), float(v), float(e)))
          for o, lo, hi, v, e in zip(_ORIGINS, robot.Q_MIN, robot.Q_MAX, robot.QD_MAX, robot.TAU_MAX)]
FIXED = [
    ("panda_joint8", "panda_link7", "panda_link8", "panda_link7", (0, 0, robot.FLANGE_D), (0, 0, 0)),
    ("panda_hand_joint", "panda_link8", "panda_hand", "panda_link8", (0, 0, 0), (0, 0, -math.pi / 4)),
    # Control frame: flange + 0.1034 m along the flange z, no rotation (pose relative to the flange).
    ("panda_ee_joint", "panda_hand", "panda_ee", "panda_link8", (0, 0, robot.EE_OFFSET), (0, 0, 0)),
]
# Fingers welded open: each finger's inner face sits FINGER_OPENING from the hand's y = 0 plane.
FINGER_OPENING = 0.012
FINGERS = [
    ("panda_finger_joint1", "panda_leftfinger", (0, FINGER_OPENING, 0.0584), +1),
    ("panda_finger_joint2", "panda_rightfinger", (0, -FINGER_OPENING, 0.0584), -1),
]
JOINT_DAMPING = 0.1  # N m s / rad; Franka publishes none. Small; the joint PD supplies the damping.

# link: mass, com, (ixx, ixy, ixz, iyy, iyz, izz)
INERTIA = {
    "panda_link0": (0.629769, (-0.041018, -0.00014, 0.049974), (0.00315, 8.2904e-07, 0.00015, 0.00388, 8.2299e-06, 0.004285)),
    "panda_link1": (4.970684, (0.003875, 0.002081, -0.04762), (0.70337, -0.000139, 0.006772, 0.70661, 0.019169, 0.009117)),
    "panda_link2": (0.646926, (-0.003141, -0.02872, 0.003495), (0.007962, -0.003925, 0.010254, 0.02811, 0.000704, 0.025995)),
    "panda_link3": (3.228604, (2.7518e-02, 3.9252e-02, -6.6502e-02), (0.037242, -0.004761, -0.011396, 0.036155, -0.012805, 0.01083)),
    "panda_link4": (3.587895, (-5.317e-02, 1.04419e-01, 2.7454e-02), (0.025853, 0.007796, -0.001332, 0.019552, 0.008641, 0.028323)),
    "panda_link5": (1.225946, (-1.1953e-02, 4.1065e-02, -3.8437e-02), (0.035549, -0.002117, -0.004037, 0.029474, 0.000229, 0.008627)),
    "panda_link6": (1.666555, (6.0149e-02, -1.4117e-02, -1.0517e-02), (0.001964, 0.000109, -0.001158, 0.004354, 0.000341, 0.005433)),
    "panda_link7": (0.735522, (1.0517e-02, -4.252e-03, 6.1597e-02), (0.012516, -0.000428, -0.001196, 0.010027, -0.000741, 0.004815)),
    "panda_link8": (0.0, (0, 0, 0), (0, 0, 0, 0, 0, 0)),
    "panda_hand": (0.73, (-0.01, 0, 0.03), (0.001, 0, 0, 0.0025, 0, 0.0017)),
    "panda_leftfinger": (0.015, (0, 0, 0), (2.375e-06, 0, 0, 2.375e-06, 0, 7.5e-07)),
    "panda_rightfinger": (0.015, (0, 0, 0), (2.375e-06, 0, 0, 2.375e-06, 0, 7.5e-07)),
    "panda_ee": (0.0, (0, 0, 0), (0, 0, 0, 0, 0, 0)),
}

# Franka's collision capsules: (link, radius, sphere centre A, sphere centre B).
CAPSULES = [
    ("panda_link0", 0.09, (-0.06, 0, 0.06), (-0.09, 0, 0.06)),
    ("panda_link1", 0.09, (0, 0, -0.05), (0, 0, -0.333)),
    ("panda_link2", 0.09, (0, 0, 0.06), (0, 0, -0.06)),
    ("panda_link3", 0.09, (0, 0, -0.07), (0, 0, -0.22)),
    ("panda_link4", 0.09, (0, 0, 0.06), (0, 0, -0.06)),
    ("panda_link5", 0.09, (0, 0, -0.21), (0, 0, -0.31)),
    ("panda_link5", 0.055, (0, 0.08, -0.06), (0, 0.08, -0.2)),
    ("panda_link6", 0.08, (0, 0, 0.01), (0, 0, -0.07)),
    ("panda_link7", 0.07, (0, 0, 0.08), (0, 0, -0.06)),
    ("panda_link7", 0.045, (0.043535534, 0.043535534, 0.09), (0.036464466, 0.036464466, 0.09)),
    ("panda_hand", 0.05, (0, -0.075, 0.03), (0, 0.075, 0.03)),
    ("panda_leftfinger", 0.015, (0, 0.015, 0.015), (0, 0.015, 0.045)),
    ("panda_rightfinger", 0.015, (0, -0.015, 0.015), (0, -0.015, 0.045)),
]

WHITE = (0.93, 0.93, 0.93, 1.0)
GREY = (0.55, 0.56, 0.58, 1.0)
DARK = (0.18, 0.18, 0.2, 1.0)
VISUAL_RADIUS_SCALE = 0.72  # Franka's capsules are coarse; the drawn links are slimmer.


def _f(x: float) -> str:
    x = float(x)
    if x == 0.0:
        return "0"
    s = repr(x)  # shortest string that round-trips exactly
    return s[:-2] if s.endswith(".0") else s


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


def _capsule_pose(a, b):
    """xyz, rpy of a capsule whose axis (Drake/SDF capsules lie along z) runs from a to b."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    u = b - a
    length = float(np.linalg.norm(u))
    u /= length
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(z, u)
    s, c = np.linalg.norm(axis), float(z @ u)
    if s < 1e-12:
        R = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        k = axis / s
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        ang = math.atan2(s, c)
        R = np.eye(3) + math.sin(ang) * K + (1 - math.cos(ang)) * K @ K
    # SDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll).
    pitch = math.asin(-max(-1.0, min(1.0, R[2, 0])))
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    return np.round((a + b) / 2, 12), (roll, pitch, yaw), round(length, 12)


def _material(rgba) -> str:
    return (f"<material><diffuse>{_vec(rgba)}</diffuse><ambient>{_vec(rgba)}</ambient>"
            f"<specular>0.3 0.3 0.3 1</specular></material>")


def _visual(name, xyz, rpy, geometry, rgba) -> str:
    return (f'      <visual name="{name}">\n        <pose>{_vec(xyz)} {_vec(rpy)}</pose>\n'
            f"        <geometry>{geometry}</geometry>\n        {_material(rgba)}\n      </visual>\n")


def _collision(name, xyz, rpy, geometry) -> str:
    return (f'      <collision name="{name}">\n        <pose>{_vec(xyz)} {_vec(rpy)}</pose>\n'
            f"        <geometry>{geometry}</geometry>\n"
            "        <drake:proximity_properties><drake:mu_dynamic>0.5</drake:mu_dynamic>"
            "<drake:mu_static>0.5</drake:mu_static></drake:proximity_properties>\n"
            "      </collision>\n")


def _capsule(r, length) -> str:
    return f"<capsule><radius>{_f(r)}</radius><length>{_f(length)}</length></capsule>"


def _extra_visuals(link: str) -> str:
    """Hand-made primitive details that make the drawing read as a Panda."""
    out = ""
    if link == "panda_link0":
        # Base plate and the grey foot ring.
        out += _visual("base_plate", (-0.04, 0, 0.005), (0, 0, 0),
                       "<box><size>0.23 0.2 0.01</size></box>", GREY)
        out += _visual("base_column", (0, 0, 0.08), (0, 0, 0),
                       "<cylinder><radius>0.065</radius><length>0.16</length></cylinder>", WHITE)
    if link == "panda_link7":
        # Dark flange disc.
        out += _visual("flange", (0, 0, 0.1), (0, 0, 0),
                       "<cylinder><radius>0.045</radius><length>0.014</length></cylinder>", DARK)
    if link == "panda_hand":
        out += _visual("hand_body", (0, 0, 0.03), (0, 0, 0),
                       "<box><size>0.06 0.2 0.058</size></box>", WHITE)
        out += _visual("hand_band", (0, 0, 0.004), (0, 0, 0),
                       "<cylinder><radius>0.04</radius><length>0.008</length></cylinder>", DARK)
    if link in ("panda_leftfinger", "panda_rightfinger"):
        sign = 1.0 if link == "panda_leftfinger" else -1.0
        out += _visual("finger", (0, sign * 0.009, 0.027), (0, 0, 0),
                       "<box><size>0.02 0.018 0.054</size></box>", DARK)
    return out


def _link(name: str, pose_relative_to: str | None) -> str:
    mass, com, (ixx, ixy, ixz, iyy, iyz, izz) = INERTIA[name]
    pose = f'    <pose relative_to="{pose_relative_to}"/>\n' if pose_relative_to else ""
    body = f'    <link name="{name}">\n{pose}'
    body += (f"      <inertial>\n        <pose>{_vec(com)} 0 0 0</pose>\n        <mass>{_f(mass)}</mass>\n"
             f"        <inertia><ixx>{_f(ixx)}</ixx><ixy>{_f(ixy)}</ixy><ixz>{_f(ixz)}</ixz>"
             f"<iyy>{_f(iyy)}</iyy><iyz>{_f(iyz)}</iyz><izz>{_f(izz)}</izz></inertia>\n      </inertial>\n")
    k = 0
    for link, r, a, b in CAPSULES:
        if link != name:
            continue
        xyz, rpy, length = _capsule_pose(a, b)
        body += _collision(f"collision_{k}", xyz, rpy, _capsule(r, length))
        if not link.startswith("panda_hand") and "finger" not in link:
            colour = DARK if (link == "panda_link7" and k == 1) else WHITE
            body += _visual(f"visual_{k}", xyz, rpy, _capsule(VISUAL_RADIUS_SCALE * r, length), colour)
        k += 1
    body += _extra_visuals(name)
    body += "    </link>\n"
    return body


def make_sdf() -> str:
    out = ['<?xml version="1.0"?>\n',
           "<!-- GENERATED by make_panda_sdf.py from the published Franka Panda parameters. Do not edit. -->\n",
           '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">\n  <model name="panda">\n']
    out.append(_link("panda_link0", None))
    for name, parent, child, xyz, rpy, (lo, hi, vel, eff) in JOINTS:
        out.append(
            f'    <joint name="{name}" type="revolute">\n'
            f'      <pose relative_to="{parent}">{_vec(xyz)} {_vec(rpy)}</pose>\n'
            f"      <parent>{parent}</parent>\n      <child>{child}</child>\n"
            f"      <axis>\n        <xyz>0 0 1</xyz>\n"
            f"        <limit><lower>{_f(lo)}</lower><upper>{_f(hi)}</upper>"
            f"<velocity>{_f(vel)}</velocity><effort>{_f(eff)}</effort></limit>\n"
            f"        <dynamics><damping>{_f(JOINT_DAMPING)}</damping></dynamics>\n"
            f"      </axis>\n    </joint>\n")
        out.append(_link(child, name))
    for name, parent, child, rel, xyz, rpy in FIXED:
        out.append(
            f'    <joint name="{name}" type="fixed">\n'
            f'      <pose relative_to="{rel}">{_vec(xyz)} {_vec(rpy)}</pose>\n'
            f"      <parent>{parent}</parent>\n      <child>{child}</child>\n    </joint>\n")
        out.append(_link(child, name))
    for name, child, xyz, _ in FINGERS:
        out.append(
            f'    <joint name="{name}" type="fixed">\n'
            f'      <pose relative_to="panda_hand">{_vec(xyz)} 0 0 0</pose>\n'
            f"      <parent>panda_hand</parent>\n      <child>{child}</child>\n    </joint>\n")
        out.append(_link(child, name))
    # The coarse capsules of non-adjacent links overlap in ordinary poses (e.g. link1 / link3 when
    # joint 2 bends), so self-collision inside one arm is filtered; the controller keeps the arm
    # out of self-contact, not the contact solver.
    members = "".join(f"      <drake:member>{name}</drake:member>\n" for name in INERTIA)
    out.append('    <drake:collision_filter_group name="arm_self">\n' + members +
               "      <drake:ignored_collision_filter_group>arm_self</drake:ignored_collision_filter_group>\n"
               "    </drake:collision_filter_group>\n")
    out.append("  </model>\n</sdf>\n")
    return "".join(out)


if __name__ == "__main__":
    path = Path(__file__).with_name("panda.sdf")
    path.write_text(make_sdf())
    print(f"wrote {path}")
