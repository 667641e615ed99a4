"""Episodes to draw, as ``Trace``s: from a policy file on a Gymnasium backend or the MJX env
(``mjx_reach.episodes``, the evaluation's own episode loops and goals), or from a robot log."""

from __future__ import annotations

import csv
from dataclasses import dataclass

import jax
import numpy as np

import mjx_reach
from hardware import widowx
from hardware.policy import Policy
from mjx_reach.episodes import (
    EVAL_SEED,
    episode_goals,
    gym_episodes,
    jax_policy,
    policy_options,
    rollout_fn,
)
from mjx_reach.errors import ConfigError


@dataclass(frozen=True)
class Trace:
    """One episode to draw: joints (T+1, 6), end effector (T+1, 3), goal (3,)."""

    joints: np.ndarray
    ee: np.ndarray
    goal: np.ndarray
    steps: int  # the episode length the step counter shows
    label: str = ""

    @property
    def distance(self) -> np.ndarray:
        return np.linalg.norm(self.ee - self.goal, axis=-1)


def _trace(path: np.ndarray, goal, steps: int, label: str) -> Trace:
    """A trace from per-step ``[ee, joints]`` rows (the observations' first 9 values)."""
    path = np.asarray(path, dtype=np.float64)
    return Trace(path[:, 3:9], path[:, :3], np.asarray(goal, dtype=np.float64), steps, label)


def policy_goals(policy: Policy, episodes: int, seed: int = EVAL_SEED) -> np.ndarray:
    """The goals (episodes, 3) that ``mjx-reach eval`` plays for this policy's env."""
    name, options = policy_options(policy.env)
    return episode_goals(mjx_reach.make(name, **options), episodes, seed)


def gym_traces(policy: Policy, goals, backend: str = "mujoco", max_steps: int | None = None):
    """Deterministic episodes of ``policy`` towards each goal on the MuJoCo C / PyBullet env."""
    from mjx_reach.gym_env import make_env

    name, options = policy_options(policy.env)
    env = make_env(name, backend, **options)

    def act(obs):
        return policy.act(obs)

    try:
        played = gym_episodes(env, act, goals, max_steps=max_steps, record=True)
    finally:
        env.close()
    steps = env.config.episode_length
    return [_trace(p, g, steps, backend) for p, g in zip(played.paths, goals, strict=True)]


def mjx_traces(policy: Policy, episodes: int, seed: int = EVAL_SEED, max_steps: int | None = None):
    """``episodes`` parallel episodes of the MJX env on the evaluation's goals of ``seed``.

    Episodes that end early (0.5 mm) hold their last pose, so all traces have one length.
    """
    name, options = policy_options(policy.env)
    env = mjx_reach.make(name, **options)
    params, act = jax_policy(policy)
    run = jax.jit(rollout_fn(env, act, episodes, record=True))
    *_, paths = jax.device_get(run(params, jax.random.PRNGKey(seed)))
    stop = (max_steps or env.config.episode_length) + 1
    goals = episode_goals(env, episodes, seed)
    steps = env.config.episode_length
    return [_trace(p[:stop], g, steps, "mjx") for p, g in zip(paths, goals, strict=True)]


def read_log(path) -> Trace:
    """One episode of the robot runner's ``--log`` CSV (``episode_NNN.csv``) as a trace."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ConfigError(f"{path} has no rows")
    episodes = {row["episode"] for row in rows}
    if len(episodes) > 1:
        raise ConfigError(f"{path} holds episodes {sorted(episodes)}; pass one episode's file")

    def columns(names):
        return np.array([[float(row[n]) for n in names] for row in rows])

    joints = columns([f"q_{name}" for name in widowx.ACTUATED])
    ee = columns(["ee_x", "ee_y", "ee_z"])
    goal = columns(["goal_x", "goal_y", "goal_z"])[0]
    return Trace(joints, ee, goal, len(rows) - 1, "real arm")
