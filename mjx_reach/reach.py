"""The WidowX reaching env in JAX: pure ``reset(key) -> State`` and ``step(state, action)``.

Two dynamics modes (docs/reference.md#task):

* ``kinematic`` — the study's: joints are set to the new targets. The end effector comes from the
  chain read out of the compiled MuJoCo model (``mjx_reach.model.Chain``), which measured far
  faster than ``mjx.kinematics`` for the same answer (tests pin them to 1e-6 m).
* ``position`` — servo-like: position actuators track the targets over ``ctrl_dt / sim_dt``
  ``mjx.step`` substeps, their set-points moving at most at the servos' no-load speed.

One env handles one episode; batching, episode limits and auto-reset are applied from outside
(``jax.vmap`` and ``mjx_reach.wrappers``), as in MuJoCo Playground.

Domain randomisation (``ReachConfig.rand_*``, ``quantize``, ``latency``, ``obs_noise``,
``joint_offset``, ``backlash``) is drawn in ``reset`` from the reset key and kept in
``info['dr']``, so every vmapped env and every episode gets its own draw. Physics parameters
reach ``mjx.step`` through a per-env ``mjx.Model.replace`` of the randomised arrays (Playground
vmaps a randomised model the same way); under ``vmap`` the model's leaves become batched. With
every option off the env builds exactly the nominal program: no extra info keys, no extra work.
"""

from __future__ import annotations

import copy
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from hardware import observation, widowx
from mjx_reach import task
from mjx_reach.errors import ConfigError
from mjx_reach.model import chain, load_model, obstacle_model
from mjx_reach.task import ReachConfig


@struct.dataclass
class State:
    """One env's state. ``data`` is ``Joints`` (kinematic) or ``mjx.Data`` (position mode)."""

    data: Any
    obs: Any
    reward: jax.Array
    done: jax.Array
    metrics: dict
    info: dict


@struct.dataclass
class Joints:
    """Kinematic-mode sim data: the six joint values (five arm joints + gripper)."""

    qpos: jax.Array


LINK_RADIUS = 0.02
"""Half-thickness of the arm's links (m) for the kinematic-mode obstacle clearance."""


def _scale(key: jax.Array, shape, spread: float) -> jax.Array:
    """Multipliers drawn uniformly in [1 - spread, 1 + spread]."""
    return jax.random.uniform(key, shape, minval=1.0 - spread, maxval=1.0 + spread)


def _arm(values: jax.Array) -> jax.Array:
    """Six per-DoF values with the gripper's zeroed (randomisation acts on the arm joints)."""
    return values.at[5].set(0.0)


def _segment_distance(a: jax.Array, b: jax.Array, c: jax.Array) -> jax.Array:
    """Distances from point ``c`` to the segments ``a[i]``-``b[i]``."""
    ab = b - a
    t = jnp.clip(jnp.sum((c - a) * ab, -1) / jnp.maximum(jnp.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
    return jnp.linalg.norm(a + t[:, None] * ab - c, axis=-1)


class ReachEnv:
    """WidowX MKII reaching (Env1 fixed goal / Env2 random goal) for JAX trainers."""

    def __init__(self, config: ReachConfig, name: str = "WidowxReach"):
        if not isinstance(config, ReachConfig):
            raise ConfigError(
                f"ReachEnv needs a ReachConfig, not {type(config).__name__}: build one with "
                "mjx_reach.make(name, **options) or mjx_reach.env_config(name, **options)"
            )
        self.config = config
        self.name = name
        self._chain = chain()
        self._reset_ee = np.asarray(self._chain.end_effector(task.RESET_POSE))
        if config.dynamics == "position":
            self._init_physics()

    # --- sizes -------------------------------------------------------------------------------

    @property
    def action_size(self) -> int:
        return len(widowx.ACTUATED)

    @property
    def observation_size(self) -> int | dict[str, int]:
        size = observation.member_sizes(self.config.obs)
        if isinstance(size, dict):
            return size
        return size + (6 if self.config.orientation else 0)  # approach axis and target axis

    @property
    def info_keys(self) -> tuple[str, ...]:
        """The ``info`` entries ``step`` reads and writes (wrappers add their own)."""
        cfg = self.config
        extra = ("dr",) * cfg.randomized + ("goal_velocity",) * (cfg.goal_speed > 0)
        return ("goal", "target", "ee", *extra)

    @property
    def dt(self) -> float:
        return self.config.ctrl_dt

    # --- physics mode set-up -------------------------------------------------------------------

    def _init_physics(self) -> None:
        from mujoco import mjx

        cfg = self.config
        if cfg.obstacle:
            model = obstacle_model(cfg.sim_dt, tuple(cfg.obstacle_pos), cfg.obstacle_radius)
        else:
            model = load_model(cfg.sim_dt)
        if cfg.rand_friction:  # MJX sizes its friction rows by the model's non-zero entries
            model = copy.copy(model)
            model.dof_frictionloss[:5] = 1e-6
        data = mujoco.MjData(model)
        data.qpos[:5] = task.RESET_POSE[:5]
        data.qpos[5:7] = min(float(task.RESET_POSE[5]), 0.027)
        data.ctrl[:] = np.minimum(task.RESET_POSE, [*model.actuator_ctrlrange[:5, 1], 0.027])
        mujoco.mj_forward(model, data)
        self._mjx_model = mjx.put_model(model)
        self._reset_data = mjx.put_data(model, data)
        speeds = [widowx.SERVO_MODELS[s.model].no_load_speed for s in widowx.SERVOS]
        speeds[-1] = 0.05  # gripper set-point in m/s
        self._max_ctrl_step = jnp.asarray(speeds, dtype=jnp.float32) * cfg.sim_dt
        self._ctrl_high = jnp.asarray(model.actuator_ctrlrange[:, 1], dtype=jnp.float32)
        self._ctrl_low = jnp.asarray(model.actuator_ctrlrange[:, 0], dtype=jnp.float32)

    def _model(self, dr: dict | None):
        """The MJX model of this episode: the nominal one with its randomised arrays replaced."""
        m = self._mjx_model
        if dr is None or not any(k in dr for k in ("kp", "kv", "friction", "armature", "mass")):
            return m
        gain, bias = m.actuator_gainprm, m.actuator_biasprm
        if "kp" in dr:
            gain = gain.at[:, 0].multiply(dr["kp"])
            bias = bias.at[:, 1].multiply(dr["kp"])
        if "kv" in dr:
            bias = bias.at[:, 2].multiply(dr["kv"])
        changes = {"actuator_gainprm": gain, "actuator_biasprm": bias}
        if "friction" in dr:
            changes["dof_frictionloss"] = m.dof_frictionloss.at[:5].set(dr["friction"])
        if "armature" in dr:
            changes["dof_armature"] = m.dof_armature * dr["armature"]
        if "mass" in dr:
            changes["body_mass"] = m.body_mass * dr["mass"]
            changes["body_inertia"] = m.body_inertia * dr["mass"][:, None]
        return m.replace(**changes)

    def _simulate(self, data, targets: jax.Array, dr: dict | None = None):
        """Advance physics one control step with rate-limited actuator set-points."""
        from mujoco import mjx

        goal_ctrl = jnp.clip(targets, self._ctrl_low, self._ctrl_high)
        model = self._model(dr)

        def substep(data, _):
            ctrl = data.ctrl + jnp.clip(
                goal_ctrl - data.ctrl, -self._max_ctrl_step, self._max_ctrl_step
            )
            return mjx.step(model, data.replace(ctrl=ctrl)), None

        data, _ = jax.lax.scan(substep, data, None, length=self.config.substeps)
        return data

    # --- the env -------------------------------------------------------------------------------

    def sample_goal(self, key: jax.Array) -> jax.Array:
        if self.config.goal == "fixed":
            return jnp.asarray(self.config.fixed_goal, dtype=jnp.float32)
        return jax.random.uniform(key, (3,), minval=task.GOAL_LOW, maxval=task.GOAL_HIGH)

    def sample_randomization(self, key: jax.Array) -> dict:
        """One episode's draw of every enabled randomisation (``info['dr']``)."""
        cfg = self.config
        k = dict(
            zip(
                ("kp", "kv", "fr", "arm", "mass", "off", "bl", "lat", "obs"),
                jax.random.split(key, 9),
                strict=True,
            )
        )
        dr = {}
        if cfg.rand_kp:
            dr["kp"] = _scale(k["kp"], (6,), cfg.rand_kp)
        if cfg.rand_kv:
            dr["kv"] = _scale(k["kv"], (6,), cfg.rand_kv)
        if cfg.rand_friction:
            dr["friction"] = jax.random.uniform(k["fr"], (5,), maxval=cfg.rand_friction)
        if cfg.rand_armature:
            dr["armature"] = _scale(k["arm"], self._mjx_model.dof_armature.shape, cfg.rand_armature)
        if cfg.rand_mass:
            dr["mass"] = _scale(k["mass"], self._mjx_model.body_mass.shape, cfg.rand_mass)
        if cfg.joint_offset:
            a = cfg.joint_offset
            dr["offset"] = _arm(jax.random.uniform(k["off"], (6,), minval=-a, maxval=a))
        if cfg.backlash:
            dr["backlash"] = _arm(jax.random.uniform(k["bl"], (6,), maxval=cfg.backlash))
            dr["play"] = jnp.asarray(task.RESET_POSE)  # the joints behind the dead band
        if cfg.latency:
            dr["latency"] = jax.random.randint(k["lat"], (), 0, cfg.latency + 1)
            dr["queue"] = jnp.zeros((cfg.latency, self.action_size), jnp.float32)
        if cfg.obs_noise:
            dr["key"] = k["obs"]
        return dr

    def _sense(self, joints: jax.Array, ee: jax.Array, dr: dict | None):
        """Observed (joints, end effector, noise key): calibration offset, noise, ticks.

        The robot PC computes the end effector from the joints it reads, so here too the
        observed end effector is the chain's FK of the observed joints.
        """
        cfg = self.config
        if dr is None or not (cfg.joint_offset or cfg.obs_noise or cfg.quantize):
            return joints, ee, None
        key = None
        if cfg.joint_offset:
            joints = joints + dr["offset"]
        if cfg.obs_noise:
            key, sub = jax.random.split(dr["key"])
            joints = joints + _arm(cfg.obs_noise * jax.random.normal(sub, (6,)))
        if cfg.quantize:
            joints = task.quantize(joints, jnp)
        return joints, self._chain.end_effector(joints), key

    def _observe(self, ee, joints, goal):
        obs = task.observation(self.config.obs, ee, joints, goal, jnp)
        if self.config.orientation:
            target = jnp.asarray(self._target_axis)
            obs = jnp.concatenate([obs, self._chain.approach_axis(joints), target], axis=-1)
        return obs

    @property
    def _target_axis(self) -> np.ndarray:
        axis = np.asarray(self.config.target_axis, dtype=np.float32)
        return axis / np.linalg.norm(axis)

    def _collision(self, data, joints: jax.Array) -> jax.Array:
        """Whether the arm touches the obstacle: MJX contacts (physics) or chain clearance."""
        cfg = self.config
        if cfg.dynamics == "position":
            return jnp.any(data._impl.contact.dist < 0.0)
        pts = self._chain.points(joints)
        shoulder = jnp.asarray(self._chain.base_pos + self._chain.offsets[0])[None]
        a = jnp.concatenate([shoulder, pts[:-1]])
        d = _segment_distance(a, pts, jnp.asarray(cfg.obstacle_pos, jnp.float32))
        return jnp.min(d) < cfg.obstacle_radius + LINK_RADIUS

    def _move_goal(self, goal: jax.Array, velocity: jax.Array):
        """The goal one control step on, reflected off the walls of the goal region."""
        goal = goal + velocity * self.config.ctrl_dt
        high, low = jnp.asarray(task.GOAL_HIGH), jnp.asarray(task.GOAL_LOW)
        over, under = goal > high, goal < low
        goal = jnp.where(over, 2 * high - goal, jnp.where(under, 2 * low - goal, goal))
        return jnp.clip(goal, low, high), jnp.where(over | under, -velocity, velocity)

    def _metrics(self, d, accepted, collision, penalty) -> dict:
        metrics = {"distance": d, **task.success_metrics(d, jnp), "rejected": 1.0 - accepted}
        if self.config.obstacle:
            metrics["collision"] = collision.astype(jnp.float32)
        if self.config.penalized:
            metrics["penalty"] = jnp.asarray(penalty, jnp.float32)
        return metrics

    def reset(self, key: jax.Array) -> State:
        """Reset to the paper's reset pose with a goal (and randomisation) drawn for this episode.

        The goal comes from ``key`` itself, so randomised and nominal envs share their goals.
        """
        cfg = self.config
        goal = self.sample_goal(key)
        joints = jnp.asarray(task.RESET_POSE)
        ee = jnp.asarray(self._reset_ee)
        if cfg.dynamics == "position":
            data = self._reset_data
        else:
            data = Joints(qpos=joints)
        info = {"goal": goal, "target": joints, "ee": ee}
        dr = None
        if cfg.randomized:
            dr = self.sample_randomization(jax.random.fold_in(key, 1))
        if cfg.goal_speed > 0:
            v = jax.random.normal(jax.random.fold_in(key, 2), (3,))
            info["goal_velocity"] = cfg.goal_speed * v / jnp.linalg.norm(v)
        seen_joints, seen_ee, noise_key = self._sense(joints, ee, dr)
        if dr is not None:
            info["dr"] = dr if noise_key is None else {**dr, "key": noise_key}
        d = task.distance(ee, goal, jnp)
        collision = self._collision(data, joints) if cfg.obstacle else None
        metrics = self._metrics(d, jnp.float32(1), collision, jnp.float32(0))
        obs = self._observe(seen_ee, seen_joints, goal)
        return State(data, obs, jnp.float32(0), jnp.float32(0), metrics, info)

    def step(self, state: State, action: jax.Array) -> State:
        """Apply one action: new joint targets, workspace check, dynamics, reward."""
        cfg = self.config
        goal, prev_target = state.info["goal"], state.info["target"]
        info = dict(state.info)
        dr = dict(state.info["dr"]) if cfg.randomized else None
        applied = action
        if cfg.latency:  # the action of ``latency`` steps ago reaches the servos now
            recent = jnp.concatenate([action[None], dr["queue"]])
            applied, dr["queue"] = recent[dr["latency"]], recent[:-1]
        move = task.apply_action(
            prev_target, applied, self._chain.end_effector, jnp, cfg.action_scale
        )
        target, accepted = move.target, move.accepted
        drive = target
        if cfg.backlash:  # the joints follow the command only once it leaves the dead band
            half = dr["backlash"] / 2
            drive = dr["play"] = jnp.clip(dr["play"], target - half, target + half)
        if cfg.dynamics == "position":
            data = self._simulate(state.data, drive, dr)
            joints = jnp.concatenate([data.qpos[:5], data.qpos[5:6]])
        else:
            data = Joints(qpos=drive)
            joints = drive
        if cfg.goal_speed > 0:
            goal, info["goal_velocity"] = self._move_goal(goal, state.info["goal_velocity"])
        ee = self._chain.end_effector(joints)
        d = task.distance(ee, goal, jnp)
        penalty = jnp.float32(0)  # the reward's terms beyond the goal reward
        if cfg.orientation:
            alignment = jnp.dot(self._chain.approach_axis(joints), jnp.asarray(self._target_axis))
            penalty = penalty + cfg.orientation_weight * (1.0 - alignment)
        collision = None
        if cfg.obstacle:
            collision = self._collision(data, joints)
            penalty = penalty + cfg.collision_penalty * collision
        if cfg.workspace_penalty:
            penalty = penalty + cfg.workspace_penalty * move.overshoot
        reward = task.reward(cfg, ee, goal, action, state.metrics["distance"], jnp)
        if cfg.penalized:
            reward = reward - penalty
        done = (d < widowx.EARLY_STOP_DISTANCE) if cfg.termination else jnp.bool_(False)
        seen_joints, seen_ee, noise_key = self._sense(joints, ee, dr)
        if dr is not None:
            info["dr"] = dr if noise_key is None else {**dr, "key": noise_key}
        info.update(goal=goal, target=target, ee=ee)
        return state.replace(
            data=data,
            obs=self._observe(seen_ee, seen_joints, goal),
            reward=reward.astype(jnp.float32),
            done=done.astype(jnp.float32),
            metrics=self._metrics(d, accepted.astype(jnp.float32), collision, penalty),
            info=info,
        )

    def compute_reward(self, achieved_goal: jax.Array, desired_goal: jax.Array) -> jax.Array:
        """Batched goal-only reward for HER relabelling (the env's own reward kind)."""
        cfg = self.config
        return task.goal_reward(cfg.reward, achieved_goal, desired_goal, jnp, cfg.sparse_threshold)
