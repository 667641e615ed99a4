"""The WidowX reaching env in JAX: pure ``reset(key) -> State`` and ``step(state, action)``.

Two dynamics modes (SPEC §3):

* ``kinematic`` — the study's: joints are set to the new targets. The end effector comes from the
  chain read out of the compiled MuJoCo model (``mjx_reach.model.Chain``), which measured far
  faster than ``mjx.kinematics`` for the same answer (tests pin them to 1e-6 m).
* ``position`` — servo-like: position actuators track the targets over ``ctrl_dt / sim_dt``
  ``mjx.step`` substeps, their set-points moving at most at the servos' no-load speed.

One env handles one episode; batching, episode limits and auto-reset are applied from outside
(``jax.vmap`` and ``mjx_reach.wrappers``), as in MuJoCo Playground.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from hardware import widowx
from mjx_reach import task
from mjx_reach.model import chain, load_model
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


class ReachEnv:
    """WidowX MKII reaching (Env1 fixed goal / Env2 random goal) for JAX trainers."""

    def __init__(self, config: ReachConfig, name: str = "WidowxReach"):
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
        if self.config.obs == "dict":
            return {"observation": 9, "achieved_goal": 3, "desired_goal": 3}
        return 9 if self.config.obs == "paper" else 15

    @property
    def dt(self) -> float:
        return self.config.ctrl_dt

    # --- physics mode set-up -------------------------------------------------------------------

    def _init_physics(self) -> None:
        from mujoco import mjx

        cfg = self.config
        model = load_model(cfg.sim_dt)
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

    def _simulate(self, data, targets: jax.Array):
        """Advance physics one control step with rate-limited actuator set-points."""
        from mujoco import mjx

        goal_ctrl = jnp.clip(targets, self._ctrl_low, self._ctrl_high)

        def substep(data, _):
            ctrl = data.ctrl + jnp.clip(
                goal_ctrl - data.ctrl, -self._max_ctrl_step, self._max_ctrl_step
            )
            return mjx.step(self._mjx_model, data.replace(ctrl=ctrl)), None

        data, _ = jax.lax.scan(substep, data, None, length=self.config.substeps)
        return data

    # --- the env -------------------------------------------------------------------------------

    def sample_goal(self, key: jax.Array) -> jax.Array:
        if self.config.goal == "fixed":
            return jnp.asarray(self.config.fixed_goal, dtype=jnp.float32)
        return jax.random.uniform(key, (3,), minval=task.GOAL_LOW, maxval=task.GOAL_HIGH)

    def _observe(self, ee, joints, goal):
        return task.observation(self.config.obs, ee, joints, goal, jnp)

    def reset(self, key: jax.Array) -> State:
        """Reset to the paper's reset pose with a goal drawn for this episode."""
        goal = self.sample_goal(key)
        joints = jnp.asarray(task.RESET_POSE)
        ee = jnp.asarray(self._reset_ee)
        if self.config.dynamics == "position":
            data = self._reset_data
        else:
            data = Joints(qpos=joints)
        d = task.distance(ee, goal, jnp)
        metrics = {"distance": d, **task.success_metrics(d, jnp), "rejected": jnp.float32(0)}
        info = {"goal": goal, "target": joints, "ee": ee}
        return State(
            data, self._observe(ee, joints, goal), jnp.float32(0), jnp.float32(0), metrics, info
        )

    def step(self, state: State, action: jax.Array) -> State:
        """Apply one action: new joint targets, workspace check, dynamics, reward."""
        cfg = self.config
        goal, prev_target = state.info["goal"], state.info["target"]
        target = task.next_targets(prev_target, action, jnp, cfg.action_scale)
        accepted = task.in_workspace(self._chain.end_effector(target), jnp)
        target = jnp.where(accepted, target, prev_target)
        if cfg.dynamics == "position":
            data = self._simulate(state.data, target)
            joints = jnp.concatenate([data.qpos[:5], data.qpos[5:6]])
        else:
            data = Joints(qpos=target)
            joints = target
        ee = self._chain.end_effector(joints)
        d = task.distance(ee, goal, jnp)
        reward = task.reward(cfg, ee, goal, action, state.metrics["distance"], jnp)
        done = (d < widowx.EARLY_STOP_DISTANCE) if cfg.termination else jnp.bool_(False)
        metrics = {
            "distance": d,
            **task.success_metrics(d, jnp),
            "rejected": 1.0 - accepted.astype(jnp.float32),
        }
        info = {**state.info, "target": target, "ee": ee}
        return state.replace(
            data=data,
            obs=self._observe(ee, joints, goal),
            reward=reward.astype(jnp.float32),
            done=done.astype(jnp.float32),
            metrics=metrics,
            info=info,
        )

    def compute_reward(self, achieved_goal: jax.Array, desired_goal: jax.Array) -> jax.Array:
        """Batched goal-only reward for HER relabelling (the env's own reward kind)."""
        cfg = self.config
        return task.goal_reward(cfg.reward, achieved_goal, desired_goal, jnp, cfg.sparse_threshold)
