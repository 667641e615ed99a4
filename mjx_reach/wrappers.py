"""Wrappers applied from outside the env: episode limit + auto-reset, and a Brax adapter.

``AutoReset`` works on one env; trainers ``jax.vmap`` its ``reset``/``step``. It draws a fresh
reset (new goal) for every episode, unlike Brax's wrapper, which replays the first reset state.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_reach.extras import require
from mjx_reach.reach import ReachEnv, State


class AutoReset:
    """Episode limit and auto-reset around a ``ReachEnv``.

    ``info`` gains ``steps``, ``truncation`` (1 where the time limit, not the task, ended the
    episode), ``episode_return``, ``rng`` and — valid where ``done`` — ``final_obs`` (the
    terminal observation, for bootstrapping) and ``final`` (return, length and metrics of the
    finished episode). ``reward``/``metrics`` stay those of the terminal step.
    """

    def __init__(self, env: ReachEnv, episode_length: int | None = None):
        self.env = env
        self.episode_length = episode_length or env.config.episode_length

    def __getattr__(self, name):
        return getattr(self.env, name)

    def _start(self, state: State, key: jax.Array) -> State:
        zero = jnp.float32(0)
        final = {"return": zero, "length": zero, **{k: zero for k in state.metrics}}
        info = {
            **state.info,
            "steps": zero,
            "truncation": zero,
            "episode_return": zero,
            "rng": key,
            "final_obs": state.obs,
            "final": final,
        }
        return state.replace(info=info)

    def reset(self, key: jax.Array) -> State:
        key, reset_key = jax.random.split(key)
        return self._start(self.env.reset(reset_key), key)

    def step(self, state: State, action: jax.Array) -> State:
        info = state.info
        state = self.env.step(state, action)
        steps = info["steps"] + 1
        episode_return = info["episode_return"] + state.reward
        timeout = steps >= self.episode_length
        done = jnp.maximum(state.done, timeout.astype(jnp.float32))
        truncation = timeout.astype(jnp.float32) * (1.0 - state.done)
        final = {"return": episode_return, "length": steps, **state.metrics}

        key, reset_key = jax.random.split(info["rng"])
        fresh = self._start(self.env.reset(reset_key), key)
        stepped = state.replace(
            done=done,
            info={
                **state.info,
                "steps": steps,
                "truncation": truncation,
                "episode_return": episode_return,
                "rng": key,
                "final_obs": state.obs,
                "final": final,
            },
        )
        is_done = done > 0

        def pick(new, old):
            return jnp.where(is_done, new, old)

        data = jax.tree.map(pick, fresh.data, stepped.data)
        obs = jax.tree.map(pick, fresh.obs, stepped.obs)
        reset_info = {
            **fresh.info,
            "final_obs": state.obs,
            "final": final,
            "truncation": truncation,
        }
        info = jax.tree.map(pick, reset_info, stepped.info)
        return stepped.replace(data=data, obs=obs, info=info)


def brax_env(env: ReachEnv):
    """A ``brax.envs.Env`` view of a ``ReachEnv`` so ``brax.training`` trainers run on it.

    Brax wraps it with its own episode, vmap and auto-reset wrappers (``brax.envs.training``).
    """
    require("brax", "the Brax adapter")
    from brax.envs.base import Env as BraxEnv
    from brax.envs.base import State as BraxState

    class BraxReach(BraxEnv):
        def __init__(self, inner: ReachEnv):
            self._inner = inner

        def _to_brax(self, s: State) -> BraxState:
            return BraxState(
                pipeline_state=s.data,
                obs=s.obs,
                reward=s.reward,
                done=s.done,
                metrics=dict(s.metrics),
                info=dict(s.info),
            )

        def reset(self, rng: jax.Array) -> BraxState:
            return self._to_brax(self._inner.reset(rng))

        def step(self, state: BraxState, action: jax.Array) -> BraxState:
            inner_info = {k: state.info[k] for k in self._inner.info_keys}
            s = State(
                state.pipeline_state,
                state.obs,
                state.reward,
                state.done,
                dict(state.metrics),
                inner_info,
            )
            out = self._to_brax(self._inner.step(s, action))
            return out.replace(
                metrics={**state.metrics, **out.metrics}, info={**state.info, **out.info}
            )

        @property
        def observation_size(self) -> int:
            return self._inner.observation_size

        @property
        def action_size(self) -> int:
            return self._inner.action_size

        @property
        def backend(self) -> str:
            return "mjx"

    return BraxReach(env)
