"""Forward kinematics of the WidowX MKII in NumPy, from the chain in ``hardware.widowx``.

The robot PC builds its observation with this; tests pin it to MuJoCo, MJX and PyBullet.
"""

from __future__ import annotations

import numpy as np

from hardware import widowx


def rpy_matrix(rpy) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw as a rotation matrix: Rz(yaw) @ Ry(pitch) @ Rx(roll)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def axis_rotation(axis, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) about a unit ``axis`` by ``angle`` (Rodrigues)."""
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    rows = [
        [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
        [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
        [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


_ARM = [link for link in widowx.CHAIN if link.kind == "revolute"]
_EE_OFFSET = next(link for link in widowx.CHAIN if link.child == widowx.EE_LINK)


def end_effector(joints: np.ndarray) -> np.ndarray:
    """End-effector position (..., 3) for arm joint angles (..., 5) (extra columns ignored)."""
    q = np.asarray(joints, dtype=np.float64)[..., : len(_ARM)]
    batch = q.shape[:-1]
    rot = np.broadcast_to(np.eye(3), batch + (3, 3))
    pos = np.zeros(batch + (3,))
    for i, link in enumerate(_ARM):
        pos = pos + rot @ np.asarray(link.xyz)
        rot = rot @ rpy_matrix(link.rpy) @ axis_rotation(link.axis, q[..., i])
    return pos + rot @ np.asarray(_EE_OFFSET.xyz)


def in_workspace(ee: np.ndarray) -> np.ndarray:
    """Whether end-effector positions lie inside the task's workspace box (SPEC §3)."""
    ee = np.asarray(ee)
    low, high = np.asarray(widowx.WORKSPACE_LOW), np.asarray(widowx.WORKSPACE_HIGH)
    return np.all((ee >= low) & (ee <= high), axis=-1)
