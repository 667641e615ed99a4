"""The generated WidowX model files and forward kinematics in every backend
(docs/reference.md#robot)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from hardware import widowx
from hardware.kinematics import end_effector
from mjx_reach.model import MODEL_PATH, URDF_PATH, chain, load_model
from models import generate

CHECKPOINTS = [
    (np.zeros(6), widowx.FK_ZERO_EE),
    (np.asarray(widowx.RESET_POSE), widowx.FK_RESET_EE),
]


def random_joints(n: int, seed: int = 0) -> np.ndarray:
    """Joint configurations uniform inside the URDF limits (arm) and the finger range."""
    low = [link.limits[0] for link in widowx.CHAIN if link.kind == "revolute"] + [0.0]
    high = [link.limits[1] for link in widowx.CHAIN if link.kind == "revolute"] + [0.027]
    return np.random.default_rng(seed).uniform(low, high, size=(n, 6))


def mujoco_fk(joints: np.ndarray) -> np.ndarray:
    model = load_model()
    data = mujoco.MjData(model)
    out = []
    for q in np.atleast_2d(joints):
        data.qpos[:5] = q[:5]
        data.qpos[5:7] = q[5]
        mujoco.mj_kinematics(model, data)
        out.append(data.site("ee").xpos.copy())
    return np.asarray(out)


@pytest.fixture(scope="module")
def mjx_fk():
    """Batched ``mjx.kinematics`` end effector, jitted once."""
    model = load_model()
    mx = mjx.put_model(model)
    site = model.site("ee").id

    def fk(q):
        data = mjx.make_data(mx).replace(qpos=jnp.concatenate([q[:5], q[5:6], q[5:6]]))
        return mjx.kinematics(mx, data).site_xpos[site]

    return jax.jit(jax.vmap(fk))


@pytest.fixture(scope="module")
def chain_fk():
    return jax.jit(jax.vmap(chain().end_effector))


def bullet_fk():
    """PyBullet end effector (gripper_rail_link frame origin) on the generated URDF."""
    pybullet = pytest.importorskip("pybullet")
    client = pybullet.connect(pybullet.DIRECT)
    robot = pybullet.loadURDF(str(URDF_PATH), useFixedBase=True, physicsClientId=client)
    infos = [pybullet.getJointInfo(robot, i, physicsClientId=client) for i in range(8)]
    index = {info[1].decode(): info[0] for info in infos}
    dofs = [index[n] for n in widowx.ARM_JOINTS + widowx.GRIPPER_JOINTS]
    ee = next(info[0] for info in infos if info[12].decode() == widowx.EE_LINK)

    def fk(joints):
        out = []
        for q in np.atleast_2d(joints):
            for dof, value in zip(dofs, [*q[:5], q[5], q[5]], strict=True):
                pybullet.resetJointState(robot, dof, value, physicsClientId=client)
            state = pybullet.getLinkState(
                robot, ee, computeForwardKinematics=True, physicsClientId=client
            )
            out.append(state[4])
        return np.asarray(out)

    return fk, lambda: pybullet.disconnect(physicsClientId=client)


BACKENDS = ("numpy", "chain", "mjx", "mujoco", "pybullet")


@pytest.fixture(scope="module", params=BACKENDS)
def fk(request, chain_fk, mjx_fk):
    """Batched end-effector function ``(n, 6) -> (n, 3)`` of one backend."""
    if request.param == "pybullet":
        bullet, disconnect = bullet_fk()
        yield bullet
        disconnect()
        return
    yield {
        "numpy": end_effector,
        "chain": lambda q: np.asarray(chain_fk(q.astype(np.float32))),
        "mjx": lambda q: np.asarray(mjx_fk(q.astype(np.float32))),
        "mujoco": mujoco_fk,
    }[request.param]


def test_model_files_match_generator():
    assert MODEL_PATH.read_text() == generate.mjcf(), "run `python -m models.generate`"
    assert URDF_PATH.read_text() == generate.urdf(), "run `python -m models.generate`"


@pytest.mark.parametrize("joints,expected", CHECKPOINTS, ids=["zeros", "reset"])
def test_fk_checkpoints(fk, joints, expected):
    np.testing.assert_allclose(fk(joints[None])[0], expected, atol=1e-4)


def test_random_configurations_agree(fk):
    """Every backend within 5e-6 m of NumPy FK, so any two agree to 1e-5 m."""
    q = random_joints(200)
    np.testing.assert_allclose(fk(q), end_effector(q), atol=5e-6)


def test_chain_matches_mjx_kinematics(chain_fk, mjx_fk):
    q = random_joints(200, seed=1).astype(np.float32)
    np.testing.assert_allclose(np.asarray(chain_fk(q)), np.asarray(mjx_fk(q)), atol=1e-6)
