"""Deterministic batched evaluation episodes on the MJX env (all episodes at once)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

EVAL_SEED = 0
"""Seed of every evaluation's episode goals (``jax.random.PRNGKey(EVAL_SEED)``, shared by all
seeds of a run): training's final eval, ``eval``, ``tune``, ``sb3``, ``render`` and
``robustness`` use it, so one run scores the same wherever its numbers are printed."""


def rollout_fn(env, act, episodes: int):
    """A jittable ``(params, key) -> (distances (E, T), lengths (E,), returns (E,))``.

    ``act(params, obs)`` gives deterministic actions for a batch of raw observations; with
    ``act=None`` the actions are uniform in [-1, 1] drawn from ``params`` (a PRNG key): the
    random reference policy. Episodes that terminate early (0.5 mm) stop accumulating; their
    later distances repeat the last one.
    """
    steps = env.config.episode_length

    def run(params, key):
        state = jax.vmap(env.reset)(jax.random.split(key, episodes))

        def step(carry, t):
            state, alive, ret, length = carry
            if act is None:
                shape = (episodes, env.action_size)
                action = jax.random.uniform(jax.random.fold_in(params, t), shape, minval=-1.0)
            else:
                action = act(params, state.obs)
            nxt = jax.vmap(env.step)(state, action)
            # freeze finished episodes so their trace ends at their last real step
            nxt = jax.tree.map(lambda n, o: jnp.where(_bcast(alive, n), n, o), nxt, state)
            ret = ret + nxt.reward * alive
            length = length + alive
            alive = alive * (1.0 - nxt.done)
            return (nxt, alive, ret, length), nxt.metrics["distance"]

        ones = jnp.ones(episodes)
        init = (state, ones, jnp.zeros(episodes), jnp.zeros(episodes))
        (_, _, ret, length), dist = jax.lax.scan(step, init, jnp.arange(steps))
        return dist.T, length.astype(jnp.int32), ret

    return run


def _bcast(mask, x):
    return mask.reshape(mask.shape + (1,) * (x.ndim - 1)) > 0


def evaluate(env, act, params, key, episodes: int = 100) -> dict[str, np.ndarray]:
    """Run ``episodes`` deterministic episodes; NumPy traces for ``hardware.metrics``."""
    dist, lengths, returns = jax.jit(rollout_fn(env, act, episodes))(params, key)
    return {
        "distances": np.asarray(dist),
        "lengths": np.asarray(lengths),
        "returns": np.asarray(returns),
    }


def episode_goals(env, key, episodes: int) -> np.ndarray:
    """The goals ``rollout_fn(...)(params, key)`` gives its episodes, for the CPU backends."""
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(key, episodes))
    return np.asarray(state.info["goal"])
