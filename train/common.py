"""Pieces every trainer shares: the trainer interface, env batching and episode statistics."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Protocol

import jax
import jax.numpy as jnp
import numpy as np
import optax

import mjx_reach
from hardware import observation
from hardware.metrics import THRESHOLDS, threshold_key
from mjx_reach.wrappers import AutoReset

EPISODE_KEYS = ("return", "distance") + tuple(f"success_{threshold_key(t)}" for t in THRESHOLDS)


@dataclass
class PolicyExport:
    """What ``train.export`` needs of a trained policy, as NumPy arrays."""

    layers: list[tuple[np.ndarray, np.ndarray]]
    obs_mean: np.ndarray
    obs_var: np.ndarray
    normalize: bool
    activation: str
    squash: str  # "tanh" | "clip"


class Trainer(Protocol):
    """One algorithm on one env, for ONE seed; the runner vmaps it over seeds.

    ``hyper`` is a dict of float32 scalars (the config's dynamic fields), so a batch of seeds or
    of tuning trials with different values trains in one compiled program.
    """

    steps_per_chunk: int

    def init(self, key: jax.Array, hyper: dict) -> Any: ...

    def chunk(self, state: Any, hyper: dict) -> tuple[Any, dict]: ...

    def act(self, state: Any, obs: jax.Array) -> jax.Array: ...

    def sample_act(self, state: Any, obs: jax.Array, key: jax.Array, hyper: dict) -> jax.Array:
        """The exploring (stochastic) policy's action(s), drawn with ``key``."""
        ...

    def export(self, state: Any) -> PolicyExport: ...


class AlgoConfig:
    """Base of per-algorithm configs: ``DYNAMIC`` names the fields that become pytree leaves."""

    DYNAMIC: tuple[str, ...] = ()

    def hyper(self) -> dict:
        return {name: jnp.float32(getattr(self, name)) for name in self.DYNAMIC}

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def with_budget(self, total_steps: int):
        """This config for a run of ``total_steps`` env steps per seed: the runner calls it
        before building the trainer, and a config whose fields follow from the budget
        (on-policy ``total_updates``) fills them; by default nothing does."""
        return self


def learning_rate(base, schedule: str, updates: int):
    """``base`` as an optax learning rate: ``linear`` to 0 over ``updates`` optimiser steps,
    else (``constant``, or ``updates`` 0: a run whose length is not known) constant."""
    if schedule == "linear" and updates > 0:
        return optax.linear_schedule(base, 0.0, updates)
    return base


def make_env(env_name: str, env_options: dict) -> AutoReset:
    """The batched-training form of a registered env: episode limit + auto-reset."""
    return AutoReset(mjx_reach.make(env_name, **env_options))


def policy_input(env, obs) -> jax.Array:
    """What the networks read of ``env``'s observations: ``hardware.observation.policy_input``
    of its layout, in JAX (a dict layout's values, or for ``dict_base`` its ``goal_base``)."""
    return observation.policy_input(env.config.obs, obs, jnp)


def obs_size(env) -> int:
    """The length of ``policy_input``'s vector."""
    size = env.observation_size
    return observation.SIZES[env.config.obs] if isinstance(size, dict) else size


def episode_stats(dones: jax.Array, finals: dict) -> dict:
    """Mean return/final distance/success over the episodes that ended in a rollout.

    ``dones`` (T, N) and ``finals`` (``info['final']`` stacked over the rollout). Returns the
    number of finished episodes too; means are NaN-free (0 when none finished).
    """
    count = dones.sum()
    denom = jnp.maximum(count, 1.0)
    stats = {"episodes": count}
    for key in EPISODE_KEYS:
        stats[key] = (finals[key] * dones).sum() / denom
    return stats


def summarise_chunk(metrics: dict) -> dict:
    """One value per metric for a chunk of updates (leading axis): episode stats weighted by
    the episodes each update finished (NaN when none did), everything else averaged."""
    counts = metrics["episodes"]
    total = counts.sum()
    out = {k: v.mean() for k, v in metrics.items() if k not in EPISODE_KEYS}
    out["episodes"] = total
    for key in EPISODE_KEYS:
        mean = (metrics[key] * counts).sum() / jnp.maximum(total, 1.0)
        out[key] = jnp.where(total > 0, mean, jnp.nan)
    return out


def init_batch(trainer, keys: jax.Array, hyper: dict):
    """The trainer's state for each (key, hyper) row, stacked: what ``jax.vmap(trainer.init)``
    gives, built one row at a time with one compiled ``init``.

    Not vmapped because a vmapped init batches the orthogonal initialisers' QR
    factorisations, and jaxlib's CPU LAPACK kernels split a batch over the XLA thread pool and
    block waiting for it; two such kernels running at once on a 2-thread pool wait for each
    other for ever (seen here: both pool threads in ``ParallelBatchMap``, training stuck in
    ``init``). Unbatched, each QR runs inline.
    """
    init = jax.jit(trainer.init)
    rows = [jax.tree.map(lambda x, i=i: x[i], hyper) for i in range(len(keys))]
    return stack_trees([init(key, row) for key, row in zip(keys, rows, strict=True)])


def stack_trees(trees: list):
    """Pytrees of one structure -> one pytree whose leaves gain a leading axis."""
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)
