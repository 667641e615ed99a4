"""Hindsight Experience Replay: goal relabelling at sample time, inside jit.

A sampled transition keeps its goal with probability ``1 / (k + 1)``; otherwise its desired goal
(in ``obs`` and ``next_obs``) becomes an achieved goal of the *same* episode, picked by the
strategy, and its reward is recomputed with the env's own batched ``compute_reward`` (less the
transition's stored ``penalty``, the env's reward terms beyond the goals, where it has any):

* ``future``: the achieved goal after a uniform step in ``[t, episode end]`` (at or after ``t``);
* ``final``: the achieved goal after the episode's last step held so far;
* ``episode``: the achieved goal after a uniform step of the episode.

Episode bounds come from ``train.replay.episode_bounds``, so episodes of any length (early
termination) and auto-reset never leak goals across episodes. With early termination on, the
termination flag is recomputed for the new goal too, as the env would have ended there.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from train import replay
from train.replay import Replay

STRATEGIES = ("future", "final", "episode")


def relabel_prob(k: float) -> float:
    """Probability of relabelling for ``k`` hindsight goals per real one (k=4 -> 0.8)."""
    return k / (k + 1.0)


def goal_times(buf: Replay, key, tau, env, strategy: str, max_len: int) -> jax.Array:
    """Absolute times whose next achieved goal is each sampled slot's hindsight goal."""
    start, end = replay.episode_bounds(buf, tau, env, max_len)
    if strategy == "final":
        return end
    low = tau if strategy == "future" else start
    u = jax.random.uniform(key, tau.shape)
    return jnp.minimum(low + jnp.floor(u * (end - low + 1)).astype(tau.dtype), end)


def sample(
    buf: Replay,
    key,
    batch: int,
    *,
    strategy: str,
    prob: float,
    max_len: int,
    compute_reward: Callable,
    stop_distance: float | None,
) -> dict:
    """A batch of transitions with HER goals; ``stop_distance`` is the early-stop radius, if any.

    Stored transitions hold dict ``obs``/``next_obs`` with ``achieved_goal``/``desired_goal``,
    ``reward`` and ``termination`` (and ``penalty``, if the env's reward has terms beyond the
    goals).
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"unknown HER strategy {strategy!r}; choose one of {STRATEGIES}")
    k_idx, k_goal, k_mask = jax.random.split(key, 3)
    tau, env = replay.sample_index(buf, k_idx, batch)
    tr = replay.gather(buf, tau, env)
    g_tau = goal_times(buf, k_goal, tau, env, strategy, max_len)
    hindsight = buf.data["next_obs"]["achieved_goal"][g_tau % buf.rows, env]
    relabel = jax.random.uniform(k_mask, (batch,)) < prob
    goal = jnp.where(relabel[:, None], hindsight, tr["obs"]["desired_goal"])
    achieved = tr["next_obs"]["achieved_goal"]
    termination = tr["termination"]
    if stop_distance is not None:
        reached = jnp.linalg.norm(achieved - goal, axis=-1) < stop_distance
        termination = jnp.where(relabel, reached.astype(termination.dtype), termination)
    return {
        **tr,
        "obs": {**tr["obs"], "desired_goal": goal},
        "next_obs": {**tr["next_obs"], "desired_goal": goal},
        "reward": (compute_reward(achieved, goal) - tr.get("penalty", 0.0)).astype(
            tr["reward"].dtype
        ),
        "termination": termination,
        "relabelled": relabel.astype(jnp.float32),
    }
