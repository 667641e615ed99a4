"""The one evaluation path: deterministic episodes of policies, scored with the study's reward.

Everything that reports a policy's numbers (training's final evaluation, ``tune``, ``sb3``,
``eval``, ``report``, ``robustness``) plays its episodes through ``mjx_reach.episodes`` and
scores them here, so a run scores the same wherever it is printed:

* ``scoring_options``: a policy file's ``meta['env']`` as env options with the study's reward
  (``STUDY_REWARD``); ``study_env`` is the MJX env of a run's options under that reward.
* ``Evaluator`` / ``stacked_rollouts``: every policy of a stack (seeds, trials) and every
  episode in one compiled call on the MJX env, all policies on the goals of ``EVAL_SEED``.
* the Gymnasium backends play the same goals (``episode_goals`` + ``gym_episodes``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

import mjx_reach
from hardware.metrics import episode_metrics
from mjx_reach.episodes import (
    EVAL_SEED,
    GymEpisodes,
    episode_goals,
    gym_episodes,
    policy_options,
    rollout_fn,
)
from mjx_reach.errors import ConfigError
from mjx_reach.task import STUDY_REWARD

__all__ = [
    "EVAL_SEED",
    "EvalError",
    "Evaluator",
    "GymEpisodes",
    "Rollouts",
    "episode_goals",
    "gym_episodes",
    "policy_options",
    "random_keys",
    "rollout_fn",
    "scoring_options",
    "stacked_rollouts",
    "study_env",
]


class EvalError(ConfigError):
    """Input that cannot be evaluated; the message names the problem and the fix."""


def scoring_options(meta_env: dict) -> tuple[str, dict]:
    """``policy_options`` with the study's reward (−d², ``STUDY_REWARD``) whatever the policy
    trained with, so every return in a table compares with the paper's and every other row."""
    name, options = policy_options(meta_env)
    return name, {**options, "reward": STUDY_REWARD}


def study_env(name: str, options: dict):
    """The MJX env ``name`` with a run's ``options`` and the study's reward: what evaluations
    of a run score on."""
    return mjx_reach.make(name, **{**options, "reward": STUDY_REWARD})


@dataclass
class Rollouts:
    """Deterministic episodes of a stack of policies: row ``i`` of each array is policy ``i``."""

    distances: np.ndarray  # (N, E, T) distance after each step
    lengths: np.ndarray  # (N, E)
    returns: np.ndarray  # (N, E), the env's reward (the study's for ``study_env``)
    timing: dict = field(default_factory=dict)  # compile_s, run_s

    def metrics(self) -> list[dict]:
        """``hardware.metrics.episode_metrics`` of each policy's episodes."""
        rows = zip(self.distances, self.lengths, self.returns, strict=True)
        return [episode_metrics(*row) for row in rows]


class Evaluator:
    """``evaluator(params) -> Rollouts``: ``episodes`` deterministic episodes of every policy of
    ``params`` (a pytree whose leaves stack the policies on a leading axis) in one compiled
    call, compiled on the first call and reused after (training loops evaluate repeatedly).
    Every policy plays the same goals, those of ``jax.random.PRNGKey(seed)``. ``noisy``:
    ``act(params, obs, key)`` samples actions (``rollout_fn``). ``act=None``:
    ``params`` are PRNG keys (``random_keys``) of uniform random actions."""

    def __init__(self, env, act, episodes: int, seed: int = EVAL_SEED, noisy: bool = False):
        batched = jax.vmap(rollout_fn(env, act, episodes, noisy=noisy), in_axes=(0, None))
        self._jit, self._key, self._compiled = jax.jit(batched), jax.random.PRNGKey(seed), None

    def __call__(self, params) -> Rollouts:
        t0 = time.perf_counter()
        if self._compiled is None:
            self._compiled = self._jit.lower(params, self._key).compile()
        t1 = time.perf_counter()
        out = jax.device_get(jax.block_until_ready(self._compiled(params, self._key)))
        timing = {"compile_s": t1 - t0, "run_s": time.perf_counter() - t1}
        return Rollouts(*(np.asarray(x) for x in out), timing=timing)


def stacked_rollouts(env, act, params, episodes: int, seed: int = EVAL_SEED) -> Rollouts:
    """One ``Evaluator`` call: the episodes of every policy of the stack ``params``."""
    return Evaluator(env, act, episodes, seed)(params)


def random_keys(seeds) -> jax.Array:
    """One uniform-action stream per seed: ``params`` of ``stacked_rollouts(env, None, ...)``."""
    return jnp.stack([jax.random.PRNGKey(s) for s in seeds])
