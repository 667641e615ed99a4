"""The reaching task as a Gymnasium env on a CPU simulator: MuJoCo C or PyBullet.

The task rules (targets, workspace check, reward, success flags, observation) are those of
``mjx_reach.task``, the same the JAX env applies; only the simulator differs:

* ``mujoco`` — the generated MJCF; kinematic mode sets ``qpos`` and runs ``mj_kinematics``,
  position mode runs ``mj_step`` substeps with rate-limited actuator set-points, as the JAX env.
* ``pybullet`` — the generated URDF (DIRECT mode, its own client); kinematic mode uses
  ``resetJointState``, position mode ``POSITION_CONTROL`` substeps at the servos' torque limits.

``make_env`` is the Gymnasium entry point: a dict layout gives ``WidowxReachGoalEnv``, a
Gymnasium-Robotics style goal env with a batched ``compute_reward`` for SB3's HerReplayBuffer.
``info`` holds ``distance``, the ``success_*mm`` flags of every success radius, ``rejected`` and
``is_success`` — success at ``config.sparse_threshold`` (20 mm by default), the radius at which the
sparse reward is 0, so HER's notion of reaching and SB3's success rate agree — and, with
``workspace_penalty``, the step's ``penalty`` (subtracted from the reward; the goal env's
``compute_reward`` subtracts it again from relabelled rewards).

Episodes end at 0.5 mm when ``config.termination`` and are truncated after
``config.episode_length`` steps; the registered ids add Gymnasium's ``TimeLimit`` at 100 steps
(pass ``max_episode_steps`` to ``gymnasium.make`` when changing ``episode_length``).
"""

from __future__ import annotations

import functools

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces

from hardware import observation, widowx
from hardware.kinematics import end_effector
from mjx_reach import task
from mjx_reach.errors import ConfigError, did_you_mean
from mjx_reach.extras import require
from mjx_reach.model import URDF_PATH, load_model
from mjx_reach.registry import env_config
from mjx_reach.task import ReachConfig

BACKENDS = ("mujoco", "pybullet")
GRIPPER_SPEED = 0.05
"""Gripper set-point speed (m/s); the arm joints' set-points move at their servos' no-load speed."""

SUPPORTED_OPTIONS = frozenset(
    (
        "goal",
        "obs",
        "reward",
        "dynamics",
        "termination",
        "episode_length",
        "sparse_threshold",
        "workspace_penalty",
        "action_penalty",
        "action_scale",
        "ctrl_dt",
        "sim_dt",
        "fixed_goal",
    )
)
"""ReachConfig fields these backends implement; any other must keep its default (JAX env only)."""

POSITION_BOUND = 1.0
"""Observation bound (m) of every position entry: the arm reaches about 0.55 m from the origin."""


def setpoint_steps(sim_dt: float) -> np.ndarray:
    """Largest change of each of the six actuator set-points per substep (the JAX env's rule)."""
    speeds = [widowx.SERVO_MODELS[s.model].no_load_speed for s in widowx.SERVOS]
    speeds[-1] = GRIPPER_SPEED
    return np.asarray(speeds) * sim_dt


class MujocoSim:
    """MuJoCo C backend on the generated MJCF."""

    def __init__(self, config: ReachConfig):
        self.config = config
        self.model = load_model(config.sim_dt)
        self.data = mujoco.MjData(self.model)
        self._ee = self.model.site("ee").id
        self._low, self._high = self.model.actuator_ctrlrange.T
        self._max_step = setpoint_steps(config.sim_dt)
        self._finger_max = float(self.model.jnt_range[5, 1])

    def reset(self, joints: np.ndarray) -> None:
        """At rest in ``joints`` (six values), actuators holding that pose."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.ctrl[:] = np.clip(joints, self._low, self._high)
        self.teleport(joints)
        if self.config.dynamics == "position":
            mujoco.mj_forward(self.model, self.data)

    def teleport(self, joints: np.ndarray) -> None:
        self.data.qpos[:5] = joints[:5]
        self.data.qpos[5:7] = min(float(joints[5]), self._finger_max)
        mujoco.mj_kinematics(self.model, self.data)

    def track(self, targets: np.ndarray) -> None:
        """One control step of physics; set-points move towards ``targets`` rate-limited."""
        goal = np.clip(targets, self._low, self._high)
        for _ in range(self.config.substeps):
            ctrl = self.data.ctrl
            ctrl += np.clip(goal - ctrl, -self._max_step, self._max_step)
            mujoco.mj_step(self.model, self.data)
        mujoco.mj_kinematics(self.model, self.data)  # site positions of the final qpos

    def joints(self) -> np.ndarray:
        return np.concatenate([self.data.qpos[:5], self.data.qpos[5:6]])

    def end_effector(self) -> np.ndarray:
        return self.data.site_xpos[self._ee].copy()

    def close(self) -> None:
        pass


class _Client:
    """PyBullet's functions bound to one physics client (what ``BulletClient`` does, minus its
    ``__del__``, which raises at interpreter exit)."""

    def __init__(self, pybullet, client: int):
        self._pybullet = pybullet
        self._client = client

    def __getattr__(self, name):
        return functools.partial(getattr(self._pybullet, name), physicsClientId=self._client)


class BulletSim:
    """PyBullet backend on the generated URDF, in DIRECT mode with its own client.

    PyBullet ignores URDF ``mimic``, so both gripper fingers are always commanded together.
    """

    POSITION_GAIN = 0.3
    VELOCITY_GAIN = 1.0

    def __init__(self, config: ReachConfig):
        require("pybullet", "the Gymnasium env's pybullet backend")
        import pybullet

        self.config = config
        self._pybullet = pybullet
        self._client = pybullet.connect(pybullet.DIRECT)
        self._p = p = _Client(pybullet, self._client)
        p.setGravity(0.0, 0.0, -9.81)
        p.setTimeStep(config.sim_dt)
        self._robot = p.loadURDF(
            str(URDF_PATH), useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE
        )
        infos = [p.getJointInfo(self._robot, i) for i in range(p.getNumJoints(self._robot))]
        index = {info[1].decode(): info[0] for info in infos}
        self._dofs = [index[name] for name in widowx.ARM_JOINTS + widowx.GRIPPER_JOINTS]
        self._ee = next(info[0] for info in infos if info[12].decode() == widowx.EE_LINK)
        self._low = np.array([infos[i][8] for i in self._dofs[:6]])
        self._high = np.array([infos[i][9] for i in self._dofs[:6]])
        self._forces = [infos[i][10] for i in self._dofs]
        self._max_step = setpoint_steps(config.sim_dt)
        for link in range(-1, len(infos)):  # no damping beyond the actuators', as in MuJoCo
            p.changeDynamics(self._robot, link, linearDamping=0.0, angularDamping=0.0)
        self._ctrl = np.zeros(6)

    @staticmethod
    def _both_fingers(values: np.ndarray) -> list[float]:
        return [*map(float, values[:5]), float(values[5]), float(values[5])]

    def reset(self, joints: np.ndarray) -> None:
        self._ctrl = np.clip(joints, self._low, self._high)
        self.teleport(joints)

    def teleport(self, joints: np.ndarray) -> None:
        values = np.concatenate([joints[:5], [min(float(joints[5]), self._high[5])]])
        for dof, value in zip(self._dofs, self._both_fingers(values), strict=True):
            self._p.resetJointState(self._robot, dof, value, targetVelocity=0.0)

    def track(self, targets: np.ndarray) -> None:
        """One control step of ``POSITION_CONTROL`` substeps towards rate-limited set-points."""
        goal = np.clip(targets, self._low, self._high)
        n = len(self._dofs)
        for _ in range(self.config.substeps):
            self._ctrl = self._ctrl + np.clip(goal - self._ctrl, -self._max_step, self._max_step)
            self._p.setJointMotorControlArray(
                self._robot,
                self._dofs,
                self._pybullet.POSITION_CONTROL,
                targetPositions=self._both_fingers(self._ctrl),
                forces=self._forces,
                positionGains=[self.POSITION_GAIN] * n,
                velocityGains=[self.VELOCITY_GAIN] * n,
            )
            self._p.stepSimulation()

    def joints(self) -> np.ndarray:
        return np.array([s[0] for s in self._p.getJointStates(self._robot, self._dofs[:6])])

    def end_effector(self) -> np.ndarray:
        state = self._p.getLinkState(self._robot, self._ee, computeForwardKinematics=True)
        return np.asarray(state[4])  # the link frame's origin, not its centre of mass

    def close(self) -> None:
        if self._client is not None:
            self._pybullet.disconnect(physicsClientId=self._client)
            self._client = None


SIMULATORS = {"mujoco": MujocoSim, "pybullet": BulletSim}


def _box(low, high) -> spaces.Box:
    return spaces.Box(np.asarray(low, np.float32), np.asarray(high, np.float32), dtype=np.float32)


def observation_space(layout: str) -> spaces.Space:
    """Bounded spaces from the layout's members (``hardware.observation.LAYOUTS``): positions
    within ``POSITION_BOUND``, joints within their physical range."""

    def bounds(name: str) -> tuple[list, list]:
        if name == "joints":
            return [-np.pi] * 5 + [-0.01], [np.pi] * 5 + [0.04]
        size = observation.MEMBERS[name]
        return [-POSITION_BOUND] * size, [POSITION_BOUND] * size

    def box(names) -> spaces.Box:
        low, high = zip(*(bounds(name) for name in names), strict=True)
        return _box(sum(low, []), sum(high, []))

    spec = observation.LAYOUTS[layout]
    if isinstance(spec, dict):
        return spaces.Dict({key: box(names) for key, names in spec.items()})
    return box(spec)


class WidowxReachEnv(gymnasium.Env):
    """WidowX MKII reaching (Env1/Env2) on MuJoCo C or PyBullet; actions in [-1, 1]^6."""

    metadata = {"render_modes": []}

    def __init__(self, config: ReachConfig, backend: str = "mujoco"):
        if backend not in SIMULATORS:
            hint = did_you_mean(backend, BACKENDS)
            raise ConfigError(f"unknown backend {backend!r}{hint}; choose one of {BACKENDS}")
        defaults = ReachConfig()
        unsupported = [
            name
            for name in ReachConfig.option_names()
            if name not in SUPPORTED_OPTIONS and getattr(config, name) != getattr(defaults, name)
        ]
        if unsupported:
            raise ConfigError(
                f"options {unsupported} exist only in the JAX env (mjx_reach.make); the "
                f"Gymnasium backends support {sorted(SUPPORTED_OPTIONS)}"
            )
        self.config = config
        self.backend = backend
        self.sim = SIMULATORS[backend](config)
        self.action_space = _box(-np.ones(6), np.ones(6))
        self.observation_space = observation_space(config.obs)
        self._goal = np.asarray(config.fixed_goal, dtype=np.float32)
        self._target = task.RESET_POSE.copy()
        self._distance = np.float32(0)
        self._steps = 0

    def _joints(self) -> np.ndarray:
        if self.config.dynamics == "position":
            return self.sim.joints().astype(np.float32)
        return self._target.copy()

    def _observe(self, ee: np.ndarray, joints: np.ndarray):
        return task.observation(self.config.obs, ee, joints, self._goal.copy(), np)

    def _info(self, d, accepted: bool, penalty: float = 0.0) -> dict:
        info = {
            "distance": float(d),
            **{k: float(v) for k, v in task.success_metrics(d, np).items()},
            "rejected": float(not accepted),
            "is_success": float(d <= self.config.sparse_threshold),
        }
        if self.config.penalized:
            info["penalty"] = float(penalty)
        return info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset pose at rest; the goal is fixed, drawn uniformly, or ``options['goal']``."""
        super().reset(seed=seed)
        if options and "goal" in options:
            goal = options["goal"]
        elif self.config.goal == "fixed":
            goal = self.config.fixed_goal
        else:
            goal = self.np_random.uniform(task.GOAL_LOW, task.GOAL_HIGH)
        self._goal = np.asarray(goal, dtype=np.float32)
        self._target = task.RESET_POSE.copy()
        self._steps = 0
        self.sim.reset(self._target)
        ee = self.sim.end_effector().astype(np.float32)
        self._distance = task.distance(ee, self._goal, np)
        return self._observe(ee, self._joints()), self._info(self._distance, True)

    def step(self, action):
        """New joint targets (rejected if the end effector would leave the workspace), then
        teleport (kinematic) or one control step of physics (position)."""
        cfg = self.config
        action = np.asarray(action, dtype=np.float32)
        move = task.apply_action(self._target, action, end_effector, np, cfg.action_scale)
        self._target, accepted = move.target, bool(move.accepted)
        if cfg.dynamics == "position":
            self.sim.track(self._target)
        else:
            self.sim.teleport(self._target)
        ee = self.sim.end_effector().astype(np.float32)
        d = task.distance(ee, self._goal, np)
        penalty = cfg.workspace_penalty * float(move.overshoot)
        reward = task.reward(cfg, ee, self._goal, action, self._distance, np) - penalty
        self._distance = d
        self._steps += 1
        terminated = bool(cfg.termination and d < widowx.EARLY_STOP_DISTANCE)
        truncated = self._steps >= cfg.episode_length
        obs = self._observe(ee, self._joints())
        return obs, float(reward), terminated, truncated, self._info(d, accepted, penalty)

    def close(self) -> None:
        self.sim.close()


class WidowxReachGoalEnv(WidowxReachEnv):
    """A dict layout as a goal env: the step reward is ``compute_reward`` of the goals."""

    def __init__(self, config: ReachConfig, backend: str = "mujoco"):
        if config.reward not in task.GOAL_ONLY_REWARDS:
            raise ConfigError(
                f"the dict layout needs a reward of the goals alone, one of "
                f"{task.GOAL_ONLY_REWARDS}, not {config.reward!r}"
            )
        super().__init__(config, backend)

    def compute_reward(self, achieved_goal, desired_goal, info=None) -> np.ndarray:
        """Rewards for goal batches (..., 3), less each transition's ``info['penalty']`` (the
        reward's terms beyond the goals, as the step reported them; SB3's HER passes the
        sampled transitions' infos)."""
        achieved = np.asarray(achieved_goal, dtype=np.float32)
        desired = np.asarray(desired_goal, dtype=np.float32)
        cfg = self.config
        reward = task.goal_reward(cfg.reward, achieved, desired, np, cfg.sparse_threshold)
        if not cfg.penalized or info is None:
            return reward
        infos = np.asarray([info] if isinstance(info, dict) else info, dtype=object)
        penalty = np.asarray([i["penalty"] for i in infos.ravel()], np.float32)
        return reward - penalty.reshape(np.shape(reward))


def make_env(name: str = "WidowxReach-Fixed-v0", backend: str = "mujoco", **options):
    """The Gymnasium env ``name`` with ReachConfig ``options`` on ``backend``."""
    config = env_config(name, **options)
    cls = WidowxReachGoalEnv if config.obs in observation.DICT_LAYOUTS else WidowxReachEnv
    return cls(config, backend)
