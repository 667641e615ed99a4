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


def _cross_matrix(axis) -> np.ndarray:
    x, y, z = axis
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def axis_rotation(axis, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) about a unit ``axis`` by ``angle`` (Rodrigues)."""
    k = _cross_matrix(axis)
    angle = np.asarray(angle, dtype=np.float64)[..., None, None]
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


_ARM = [link for link in widowx.CHAIN if link.kind == "revolute"]
_EE_OFFSET = np.asarray(next(link for link in widowx.CHAIN if link.child == widowx.EE_LINK).xyz)
# Constant per-joint pieces, computed once: offset, fixed rotation, K and K² of the axis.
_OFFSETS = [np.asarray(link.xyz, dtype=np.float64) for link in _ARM]
_FIXED = [rpy_matrix(link.rpy) for link in _ARM]
_K = [_cross_matrix(link.axis) for link in _ARM]
_K2 = [k @ k for k in _K]


def end_effector(joints: np.ndarray) -> np.ndarray:
    """End-effector position (..., 3) for arm joint angles (..., 5) (extra columns ignored)."""
    q = np.asarray(joints, dtype=np.float64)[..., : len(_ARM)]
    rot = np.eye(3)
    pos = np.zeros(3)
    for i in range(len(_ARM)):
        pos = pos + rot @ _OFFSETS[i]
        s, c = np.sin(q[..., i])[..., None, None], np.cos(q[..., i])[..., None, None]
        rot = rot @ (_FIXED[i] @ (np.eye(3) + s * _K[i] + (1.0 - c) * _K2[i]))
    return pos + rot @ _EE_OFFSET
