"""Loading the WidowX MKII MuJoCo model and the kinematic chain the JAX env evaluates.

The chain (body offsets, body rotations, joint axes) is read from the compiled MuJoCo model, so
the fast hand-written FK and ``mjx.kinematics`` share one description; a test pins them to 1e-6 m.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import jax.numpy as jnp
import mujoco
import numpy as np

from hardware import widowx

MODEL_PATH = Path(__file__).resolve().parent.parent / "models" / "widowx_mk2.xml"
URDF_PATH = MODEL_PATH.with_suffix(".urdf")
OBSTACLE_BIT = 2


@functools.lru_cache(maxsize=4)
def load_model(sim_dt: float | None = None) -> mujoco.MjModel:
    """The compiled model (cached); ``sim_dt`` overrides the integration step."""
    if not MODEL_PATH.is_file():
        raise FileNotFoundError(f"{MODEL_PATH} is missing: run `python -m models.generate`")
    model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    if sim_dt is not None:
        model.opt.timestep = sim_dt
    return model


@functools.lru_cache(maxsize=4)
def obstacle_model(sim_dt: float, pos: tuple, radius: float) -> mujoco.MjModel:
    """The model with a sphere obstacle in the world that the arm's link boxes collide with.

    Only the obstacle has ``contype``; the links get ``conaffinity``, so the arm still never
    collides with itself or the floor and MJX only adds the link-obstacle pairs.
    """
    spec = mujoco.MjSpec.from_file(str(MODEL_PATH))
    spec.option.timestep = sim_dt
    for geom in spec.geoms:
        if geom.name.endswith("_link_geom"):
            geom.conaffinity = OBSTACLE_BIT
    spec.worldbody.add_geom(
        name="obstacle",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[radius, 0, 0],
        pos=list(pos),
        contype=OBSTACLE_BIT,
        conaffinity=0,
        rgba=[0.8, 0.1, 0.1, 0.6],
    )
    return spec.compile()


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclass(frozen=True)
class Chain:
    """The arm's serial chain as constant arrays: offsets (5,3), rotations (5,3,3), axes (5,3)."""

    offsets: np.ndarray
    rotations: np.ndarray
    axes: np.ndarray
    ee_offset: np.ndarray  # end-effector site in the last arm body's frame
    base_pos: np.ndarray
    base_rot: np.ndarray

    def end_effector(self, joints: jnp.ndarray) -> jnp.ndarray:
        """End-effector position (3,) for arm joints (>= 5 values; the first five are used).

        Evaluated from the wrist outwards, ``v <- offset + rotation @ axis_rotation(q) @ v``, as
        scalar arithmetic on the constant chain with its zero entries left out: no matrix
        products, so under ``vmap`` it fuses into one elementwise kernel and stays full float32
        on GPUs (where float32 matrix products default to TF32).
        """
        return jnp.stack(self._to_world(joints, self.ee_offset, 5))

    def approach_axis(self, joints: jnp.ndarray) -> jnp.ndarray:
        """Unit vector (3,) from the wrist to the end effector: the gripper's approach axis."""
        axis = self.ee_offset / np.linalg.norm(self.ee_offset)
        return jnp.stack(self._to_world(joints, axis, 5, translate=False))

    def points(self, joints: jnp.ndarray) -> jnp.ndarray:
        """World positions (5, 3) of the elbow, wrist joints and end effector along the arm.

        With the shoulder (joint_2's origin) first, consecutive rows bound the arm's links.
        """
        origins = [self._to_world(joints, np.zeros(3), i + 1) for i in range(1, 5)]
        return jnp.stack([jnp.stack(p) for p in origins] + [self.end_effector(joints)])

    def _to_world(self, joints, v: np.ndarray, count: int, translate: bool = True) -> tuple:
        """A point (or, without ``translate``, a direction) fixed in body ``count - 1``."""
        v = tuple(float(x) for x in v)
        for i in reversed(range(count)):
            v = _rotate(self.axes[i], joints[i], v)
            v = _affine(self.rotations[i], self.offsets[i] if translate else np.zeros(3), v)
        return _affine(self.base_rot, self.base_pos if translate else np.zeros(3), v)


def _affine(m: np.ndarray, t: np.ndarray, v: tuple) -> tuple:
    """``t + m @ v`` for a constant matrix and offset, as scalars; zero entries of ``m`` skipped."""
    return tuple(
        sum((float(m[r, c]) * v[c] for c in range(3) if m[r, c] != 0), float(t[r]))
        for r in range(3)
    )


def _rotate(axis: np.ndarray, angle: jnp.ndarray, v: tuple) -> tuple:
    """Rotate ``v`` about a constant unit axis ``k`` (Rodrigues): c v + s k×v + (1 - c) k (k·v)."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    cross = _affine(k, np.zeros(3), v)
    along = _affine(np.outer(axis, axis), np.zeros(3), v)
    return tuple(c * v[r] + s * cross[r] + (1.0 - c) * along[r] for r in range(3))


@functools.lru_cache(maxsize=1)
def chain() -> Chain:
    """Read the arm chain out of the compiled model."""
    model = load_model()
    joint_ids = [model.joint(name).id for name in widowx.ARM_JOINTS]
    bodies = [int(model.jnt_bodyid[j]) for j in joint_ids]
    for j in joint_ids:
        if np.any(model.jnt_pos[j] != 0):
            raise ValueError("the chain FK assumes joint anchors at body origins")
    parent = int(model.body_parentid[bodies[0]])
    base_pos, base_rot = np.zeros(3), np.eye(3)
    while parent != 0:  # compose fixed bodies between the world and joint_1's body
        base_rot = quat_to_matrix(model.body_quat[parent]) @ base_rot
        base_pos = quat_to_matrix(model.body_quat[parent]) @ base_pos + model.body_pos[parent]
        parent = int(model.body_parentid[parent])
    site = model.site("ee")
    ee_body = int(site.bodyid[0])
    ee_offset = np.array(site.pos, dtype=np.float64)
    while ee_body != bodies[-1]:  # fold fixed bodies between wrist_2 and the EE site
        ee_offset = quat_to_matrix(model.body_quat[ee_body]) @ ee_offset + model.body_pos[ee_body]
        ee_body = int(model.body_parentid[ee_body])
    return Chain(
        offsets=np.asarray(model.body_pos[bodies], dtype=np.float32),
        rotations=np.stack([quat_to_matrix(model.body_quat[b]) for b in bodies]).astype(np.float32),
        axes=np.asarray(model.jnt_axis[joint_ids], dtype=np.float32),
        ee_offset=ee_offset.astype(np.float32),
        base_pos=base_pos.astype(np.float32),
        base_rot=base_rot.astype(np.float32),
    )
