"""Generate the WidowX MKII model files (MJCF for MuJoCo/MJX, URDF for PyBullet).

Both files come from the constants in ``hardware/widowx.py``, so the simulators cannot drift
apart. Run ``python -m models.generate`` after changing a constant; a test checks the files in
``models/`` are what this script writes.

Masses and inertias: the public URDF's are placeholders (13 kg base, 0.1 kg links, unit
inertia). Each link here carries the servo mounted on it (docs/reference.md#robot: MX-64 126 g,
MX-28 72 g, AX-12A 55 g) plus an estimate of its aluminium brackets; inertias are those of a solid
box of the link's size with that mass.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from hardware import widowx

MODELS_DIR = Path(__file__).resolve().parent
MJCF_PATH = MODELS_DIR / "widowx_mk2.xml"
URDF_PATH = MODELS_DIR / "widowx_mk2.urdf"


@dataclass(frozen=True)
class Body:
    """Mass model and primitive geometry of one link, in the link's own frame."""

    mass: float
    size: tuple[float, float, float]  # box full extents (m)
    center: tuple[float, float, float]  # box centre (m)
    rgba: str

    def inertia(self) -> tuple[float, float, float]:
        x, y, z = self.size
        m = self.mass / 12.0
        return (m * (y * y + z * z), m * (x * x + z * z), m * (x * x + y * y))


DARK, LIGHT, ORANGE = "0.15 0.15 0.15 1", "0.8 0.8 0.8 1", "0.9 0.4 0.1 1"
_SERVO = {name: model.mass for name, model in widowx.SERVO_MODELS.items()}
BODIES = {
    "arm_base_link": Body(0.55, (0.19, 0.19, 0.089), (0.0, 0.0, 0.0445), "0.2 0.2 0.2 1"),
    "shoulder_link": Body(_SERVO["MX-64"] + 0.05, (0.05, 0.06, 0.04), (0.0, 0.0, -0.01), DARK),
    "biceps_link": Body(_SERVO["MX-64"] + 0.06, (0.047, 0.04, 0.17), (0.024, 0.0, 0.071), LIGHT),
    "forearm_link": Body(_SERVO["MX-28"] + 0.04, (0.046, 0.044, 0.157), (0.0, 0.0, 0.071), LIGHT),
    "wrist_1_link": Body(_SERVO["AX-12A"] + 0.02, (0.035, 0.05, 0.06), (0.0, 0.0, 0.036), DARK),
    "wrist_2_link": Body(_SERVO["AX-12A"] + 0.02, (0.04, 0.05, 0.035), (0.0, 0.0, 0.021), DARK),
    "gripper_rail_link": Body(0.02, (0.02, 0.08, 0.01), (0.0, 0.0, 0.0), "0.3 0.3 0.3 1"),
    "gripper_1_link": Body(0.01, (0.01, 0.005, 0.03), (0.0, -0.005, 0.015), ORANGE),
    "gripper_2_link": Body(0.01, (0.01, 0.005, 0.03), (0.0, 0.005, 0.015), ORANGE),
}

# Position servos at the study's 50 % torque limit; gains give sub-millimetre gravity sag.
SERVO_OF_DOF = {s.dof: s.model for s in widowx.SERVOS}
KP = {"MX-64": 150.0, "MX-28": 80.0, "AX-12A": 40.0}
ARMATURE = {"MX-64": 0.006, "MX-28": 0.003, "AX-12A": 0.0015}  # reflected rotor inertia
DAMPING_RATIO = 1.0
GRIPPER_KP = 200.0
SIM_DT = 0.002


def _f(values) -> str:
    return " ".join(f"{v:.10g}" for v in values)


def _torque_limit(model: str) -> float:
    return widowx.SERVO_MODELS[model].stall_torque * widowx.TORQUE_LIMIT / 1023


def mjcf() -> str:
    """The MJCF text: bodies nested along the chain, actuators, an EE site and a goal marker."""
    links = {link.parent: link for link in widowx.CHAIN if link.kind != "prismatic"}
    fingers = [link for link in widowx.CHAIN if link.kind == "prismatic"]
    lines = [
        '<mujoco model="widowx_mk2">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{SIM_DT}" integrator="implicitfast"/>',
        '  <visual><global offwidth="640" offheight="480"/></visual>',
        "  <default>",
        '    <geom contype="0" conaffinity="0" density="0"/>',
        "  </default>",
        "  <worldbody>",
        '    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>',
        '    <geom name="floor" type="plane" size="0.6 0.6 0.01" rgba="0.9 0.9 0.9 1"/>',
        f'    <body name="goal" mocap="true" pos="{_f(widowx.FIXED_GOAL)}">',
        '      <geom name="goal_marker" type="sphere" size="0.008" rgba="0 1 0 0.8"/>',
        "    </body>",
    ]

    def body(name: str, indent: int) -> None:
        pad = " " * indent
        b = BODIES[name]
        lines.append(
            f'{pad}<inertial pos="{_f(b.center)}" mass="{b.mass:.6g}" '
            f'diaginertia="{_f(b.inertia())}"/>'
        )
        half = [s / 2 for s in b.size]
        lines.append(
            f'{pad}<geom name="{name}_geom" type="box" size="{_f(half)}" pos="{_f(b.center)}" '
            f'rgba="{b.rgba}"/>'
        )
        if name == widowx.EE_LINK:
            lines.append(f'{pad}<site name="ee" pos="0 0 0" size="0.005" rgba="1 0 0 1"/>')
            for f in fingers:
                lines.append(f'{pad}<body name="{f.child}" pos="{_f(f.xyz)}">')
                lines.append(
                    f'{pad}  <joint name="{f.joint}" type="slide" axis="{_f(f.axis)}" '
                    f'range="{_f(f.limits)}" damping="0.5" armature="0.001"/>'
                )
                body(f.child, indent + 2)
                lines.append(f"{pad}</body>")
        child = links.get(name)
        if child is None:
            return
        lines.append(
            f'{pad}<body name="{child.child}" pos="{_f(child.xyz)}" euler="{_f(child.rpy)}">'
        )
        if child.kind == "revolute":
            model = SERVO_OF_DOF[child.joint]
            lines.append(
                f'{pad}  <joint name="{child.joint}" type="hinge" axis="{_f(child.axis)}" '
                f'range="{_f(child.limits)}" armature="{ARMATURE[model]}"/>'
            )
        body(child.child, indent + 2)
        lines.append(f"{pad}</body>")

    lines.append('    <body name="arm_base_link" pos="0 0 0">')
    body("arm_base_link", 6)
    lines.append("    </body>")
    lines.append("  </worldbody>")
    g1, g2 = (f.joint for f in fingers)
    lines += [
        "  <equality>",
        f'    <joint joint1="{g2}" joint2="{g1}" polycoef="0 1 0 0 0"/>',
        "  </equality>",
        "  <contact>",
        '    <exclude body1="gripper_1_link" body2="gripper_2_link"/>',
        "  </contact>",
        "  <actuator>",
    ]
    for joint in widowx.ARM_JOINTS:
        model = SERVO_OF_DOF[joint]
        kp = KP[model]
        kv = 2.0 * DAMPING_RATIO * (kp * (ARMATURE[model] + 0.004)) ** 0.5
        tau = _torque_limit(model)
        lim = next(link.limits for link in widowx.CHAIN if link.joint == joint)
        lines.append(
            f'    <position name="{joint}" joint="{joint}" kp="{kp}" kv="{kv:.4g}" '
            f'ctrlrange="{_f(lim)}" forcerange="{-tau:.4g} {tau:.4g}"/>'
        )
    lines.append(
        f'    <position name="gripper" joint="{g1}" kp="{GRIPPER_KP}" kv="2" '
        f'ctrlrange="0 0.027" forcerange="-5 5"/>'
    )
    lines += ["  </actuator>", "</mujoco>", ""]
    return "\n".join(lines)


def urdf() -> str:
    """The URDF text with the same chain, masses and box geometry (PyBullet loads it)."""
    lines = ['<?xml version="1.0"?>', '<robot name="widowx_mk2">']
    for name, b in BODIES.items():
        ixx, iyy, izz = b.inertia()
        geom = f'<geometry><box size="{_f(b.size)}"/></geometry>'
        origin = f'<origin xyz="{_f(b.center)}" rpy="0 0 0"/>'
        lines += [
            f'  <link name="{name}">',
            f'    <inertial>{origin}<mass value="{b.mass:.6g}"/>'
            f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>'
            "</inertial>",
            f"    <visual>{origin}{geom}</visual>",
            f"    <collision>{origin}{geom}</collision>",
            "  </link>",
        ]
    for link in widowx.CHAIN:
        lines.append(f'  <joint name="{link.joint}" type="{link.kind}">')
        lines.append(f'    <parent link="{link.parent}"/><child link="{link.child}"/>')
        lines.append(f'    <origin xyz="{_f(link.xyz)}" rpy="{_f(link.rpy)}"/>')
        if link.axis is not None:
            lines.append(f'    <axis xyz="{_f(link.axis)}"/>')
            lo, hi = link.limits
            effort = _torque_limit(SERVO_OF_DOF.get(link.joint, "AX-12A"))
            lines.append(
                f'    <limit lower="{lo}" upper="{hi}" effort="{effort:.4g}" velocity="6"/>'
            )
        if link.joint == "gripper_prismatic_joint_2":
            lines.append('    <mimic joint="gripper_prismatic_joint_1" multiplier="1" offset="0"/>')
        lines.append("  </joint>")
    lines += ["</robot>", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    MJCF_PATH.write_text(mjcf())
    URDF_PATH.write_text(urdf())
    print(f"wrote {MJCF_PATH} and {URDF_PATH}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
