"""Deterministic evaluation episodes on the JAX env and on the Gymnasium backends.

The one episode loop of each kind: ``rollout_fn`` plays a batch of episodes on the MJX env in one
``lax.scan`` (the evaluation of training, ``eval``, ``tune``, ``robustness`` and MJX rendering);
``gym_episodes`` plays the same goals (``episode_goals``) episode by episode on a Gymnasium env
(CPU backends, SB3 summaries, rendering). ``EVAL_SEED`` seeds every evaluation's goals, and
``policy_options`` turns a policy file's env settings into the options of the env it ran on and
``jax_policy`` its NumPy forward pass into a jnp one.
Scoring (the study's reward, stacks of policies) is ``eval.rollout``'s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from hardware.metrics import episode_metrics
from hardware.observation import policy_input
from hardware.policy import Policy
from mjx_reach.activations import jax_activation, jax_squash
from mjx_reach.errors import ConfigError
from mjx_reach.registry import ENVS, env_config
from mjx_reach.task import ReachConfig

EVAL_SEED = 0
"""Seed of every evaluation's episode goals (``jax.random.PRNGKey(EVAL_SEED)``, shared by all
seeds of a run): training's final eval, ``eval``, ``tune``, ``sb3``, ``render`` and
``robustness`` use it, so one run scores the same wherever its numbers are printed."""

PAPER_SIZE = 9
"""Every observation layout starts with the study's 9 values: end effector (3), joints (6)."""


def jax_features(meta: dict):
    """``features(params, obs)``: a policy file's normalisation and hidden layers (all but the
    last of ``params['layers']``) as a jnp pass over batched raw observations."""
    hidden = jax_activation(meta["activation"])
    norm = meta["obs_norm"]

    def features(params, obs):
        x = policy_input(meta["obs_layout"], obs, jnp)
        if norm["enabled"]:
            x = (x - params["obs_mean"]) / jnp.sqrt(params["obs_var"] + norm["eps"])
            x = jnp.clip(x, -norm["clip"], norm["clip"])
        for kernel, bias in params["layers"][:-1]:
            x = hidden(x @ kernel + bias)
        return x

    return features


def jax_policy(policy: Policy):
    """``(params, act)``: the policy's weights as jnp arrays and a jnp forward pass that
    computes exactly ``Policy.act`` (normalize, hidden layers, squash) on batched raw obs."""
    features = jax_features(policy.meta)
    squash = jax_squash(policy.meta["squash"])
    params = {
        "layers": [
            (jnp.asarray(k, jnp.float32), jnp.asarray(b, jnp.float32)) for k, b in policy.layers
        ],
        "obs_mean": jnp.asarray(policy.obs_mean, jnp.float32),
        "obs_var": jnp.asarray(policy.obs_var, jnp.float32),
    }

    def act(params, obs):
        kernel, bias = params["layers"][-1]
        return squash(features(params, obs) @ kernel + bias)

    return params, act


def policy_options(meta_env: dict) -> tuple[str, dict]:
    """Env name and validated ``ReachConfig`` options of a policy file's ``meta['env']``."""
    name = meta_env.get("name")
    if name not in ENVS:
        raise ConfigError(
            f"the policy was trained on env {name!r}, which this version does not register "
            f"(known: {', '.join(ENVS)}): evaluate it with the mjx-reach version that made it"
        )
    keys = ReachConfig.option_names()
    options = {k: tuple(v) if isinstance(v, list) else v for k, v in meta_env.items() if k in keys}
    env_config(name, **options)  # validates the values
    return name, options


def rollout_fn(env, act, episodes: int, record: bool = False, noisy: bool = False):
    """A jittable ``(params, key) -> (distances (E, T), lengths (E,), returns (E,))``.

    ``act(params, obs)`` gives deterministic actions for a batch of raw observations
    (``noisy``: ``act(params, obs, step_key)`` samples them, the key drawn from ``key`` apart
    from the goals', so both modes play the same goals); with
    ``act=None`` the actions are uniform in [-1, 1] drawn from ``params`` (a PRNG key): the
    random reference policy. Episodes that terminate early (0.5 mm) stop accumulating; their
    later distances repeat the last one. ``record`` adds the first ``PAPER_SIZE`` observation
    values (end effector, joints) of every step, reset included: (E, T + 1, 9).
    """
    steps = env.config.episode_length

    def run(params, key):
        state = jax.vmap(env.reset)(jax.random.split(key, episodes))
        noise_key = jax.random.fold_in(key, 0x5EED)

        def step(carry, t):
            state, alive, ret, length = carry
            if act is None:
                shape = (episodes, env.action_size)
                action = jax.random.uniform(jax.random.fold_in(params, t), shape, minval=-1.0)
            elif noisy:
                action = act(params, state.obs, jax.random.fold_in(noise_key, t))
            else:
                action = act(params, state.obs)
            nxt = jax.vmap(env.step)(state, action)
            # freeze finished episodes so their trace ends at their last real step
            nxt = jax.tree.map(lambda n, o: jnp.where(_bcast(alive, n), n, o), nxt, state)
            ret = ret + nxt.reward * alive
            length = length + alive
            alive = alive * (1.0 - nxt.done)
            out = (nxt.metrics["distance"], _paper(nxt.obs)) if record else nxt.metrics["distance"]
            return (nxt, alive, ret, length), out

        ones = jnp.ones(episodes)
        init = (state, ones, jnp.zeros(episodes), jnp.zeros(episodes))
        (_, _, ret, length), out = jax.lax.scan(step, init, jnp.arange(steps))
        if not record:
            return out.T, length.astype(jnp.int32), ret
        dist, paper = out
        paper = jnp.concatenate([_paper(state.obs)[None], paper]).swapaxes(0, 1)
        return dist.T, length.astype(jnp.int32), ret, paper

    return run


def _bcast(mask, x):
    return mask.reshape(mask.shape + (1,) * (x.ndim - 1)) > 0


def _paper(obs):
    return (obs["observation"] if isinstance(obs, dict) else obs)[..., :PAPER_SIZE]


def episode_goals(env, episodes: int, seed: int = EVAL_SEED) -> np.ndarray:
    """The goals ``stacked_rollouts(..., seed)`` gives its episodes, for the CPU backends."""
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(seed), episodes))
    return np.asarray(state.info["goal"])


@dataclass
class GymEpisodes:
    """Episodes played on a Gymnasium env, padded as ``stacked_rollouts`` pads them."""

    distances: np.ndarray  # (E, T): after an early end the last distance repeats
    lengths: np.ndarray  # (E,)
    returns: np.ndarray  # (E,)
    paths: list[np.ndarray] = field(default_factory=list)  # with record: (length + 1, 9) each

    def metrics(self) -> dict:
        return episode_metrics(self.distances, self.lengths, self.returns)


def gym_episodes(
    env, act, goals, seed: int = EVAL_SEED, max_steps: int | None = None, record: bool = False
) -> GymEpisodes:
    """One episode per goal with ``act(obs) -> action`` (raw Gymnasium observations); episode
    ``i`` resets with ``seed + i``. ``max_steps`` cuts episodes short (rendering); ``record``
    keeps each step's end effector and joints (the observation's first 9 values)."""
    steps = max_steps or env.unwrapped.config.episode_length
    dist = np.zeros((len(goals), steps))
    lengths = np.zeros(len(goals), dtype=int)
    returns = np.zeros(len(goals))
    paths = []
    for i, goal in enumerate(np.asarray(goals, dtype=np.float32)):
        obs, _ = env.reset(seed=seed + i, options={"goal": goal})
        path = [_paper(obs)]
        for t in range(steps):
            obs, reward, terminated, truncated, info = env.step(act(obs))
            dist[i, t:] = info["distance"]
            returns[i] += reward
            lengths[i] = t + 1
            if record:
                path.append(_paper(obs))
            if terminated or truncated:
                break
        if record:
            paths.append(np.asarray(path, dtype=np.float64))
    return GymEpisodes(dist, lengths, returns, paths)
