"""The on-policy family's shared core: PPO, A2C, TRPO and ACKTR differ only in their update rule.

``OnPolicy`` implements ``train.common.Trainer`` for one seed. One update rolls out
``rollout_len`` steps of ``num_envs`` vmapped envs with a Gaussian policy (state-independent
log-std, actions clipped to [-1, 1] by the env; the deterministic action is the clipped mean),
computes GAE bootstrapping through time-limit truncation from the terminal observation, and
hands the flattened batch to the subclass's ``learn``. A chunk is ``updates_per_chunk`` updates
in a ``lax.scan``. Observations are normalized by running statistics that the export carries.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from hardware.validation import (
    Together,
    at_least,
    divides,
    fraction,
    one_of,
    option,
    positive,
    validate,
)
from train.common import (
    AlgoConfig,
    PolicyExport,
    episode_stats,
    learning_rate,
    obs_size,
    policy_input,
    summarise_chunk,
)
from train.networks import ACTIVATION_RULE, HIDDEN_RULE, MLP, mlp_layers
from train.normalization import RunningStats


@dataclass
class OnPolicyConfig(AlgoConfig):
    """Settings every on-policy algorithm has; subclasses add their update rule's."""

    num_envs: int = option(128, at_least(1))
    rollout_len: int = option(32, at_least(1))
    updates_per_chunk: int = option(10, at_least(1))
    hidden: tuple[int, ...] = option((64, 64), HIDDEN_RULE)
    activation: str = option("tanh", ACTIVATION_RULE)
    normalize_obs: bool = option(True)
    normalize_advantages: bool = option(True)
    lr_schedule: str = option("linear", one_of("linear", "constant"))
    # the learning-rate schedule's length in updates (``with_budget``)
    total_updates: int = option(0, at_least(0), filled="total_steps")
    learning_rate: float = option(3e-4, positive())
    gamma: float = option(0.99, fraction(low_open=True))
    gae_lambda: float = option(0.95, fraction())
    init_log_std: float = option(-0.5)
    reward_scale: float = option(1.0, positive())
    # weight of ``bound_penalty`` in the policy's loss (0: none)
    bound_coef: float = option(0.0, at_least(0))

    DYNAMIC = ("learning_rate", "gamma", "gae_lambda", "init_log_std", "reward_scale")

    @property
    def steps_per_update(self) -> int:
        return self.num_envs * self.rollout_len

    def with_budget(self, total_steps: int):
        """This config with the learning-rate schedule spanning ``total_steps`` env steps."""
        return dataclasses.replace(self, total_updates=-(-total_steps // self.steps_per_update))


@struct.dataclass
class OnPolicyState:
    policy: dict
    value: dict
    log_std: jax.Array
    opt_state: Any  # the update rule's own state (optimisers, K-FAC factors, ...)
    obs_stats: RunningStats
    env_state: object
    key: jax.Array
    updates: jax.Array
    env_steps: jax.Array


def divides_rollout(part: str) -> Together:
    """The rule "``part`` (minibatches) divides a rollout's ``num_envs * rollout_len`` steps"."""
    return divides(
        part,
        "steps_per_update",
        keys=("num_envs", "rollout_len"),
        label="num_envs*rollout_len",
        why=lambda c: f"({c.num_envs}*{c.rollout_len})",
    )


def gaussian_log_prob(x, mean, log_std):
    return jnp.sum(
        -0.5 * ((x - mean) / jnp.exp(log_std)) ** 2 - log_std - 0.5 * jnp.log(2 * jnp.pi), -1
    )


def gaussian_entropy(log_std):
    return jnp.sum(log_std + 0.5 * jnp.log(2 * jnp.pi * jnp.e))


def bound_penalty(mean):
    """The Gaussian's mean beyond the action bounds [-1, 1], squared, summed over actions and
    averaged over the batch. The env clips every action to the bounds, so a mean far beyond
    them has every sample clipped alike: its policy gradient vanishes and only the entropy
    bonus moves that action (wider), which left A2C seeds with the shoulder pinned at its
    limit for good. Held near the bounds, the mean stays where one update can turn it."""
    return jnp.mean(jnp.sum(jnp.square(jnp.maximum(jnp.abs(mean) - 1.0, 0.0)), -1))


def with_bound_penalty(loss, metrics: dict, mean, coef: float):
    """``loss`` plus ``coef`` × ``bound_penalty(mean)`` (logged) when ``coef`` is not 0."""
    if not coef:
        return loss, metrics
    penalty = bound_penalty(mean)
    return loss + coef * penalty, dict(metrics, bound_penalty=penalty)


def gaussian_kl(mean_old, log_std_old, mean, log_std):
    """KL(old || new) of diagonal Gaussians, per sample (summed over action dimensions)."""
    var_old, var = jnp.exp(2 * log_std_old), jnp.exp(2 * log_std)
    return jnp.sum(log_std - log_std_old + (var_old + (mean_old - mean) ** 2) / (2 * var) - 0.5, -1)


def kl_shrink(kl, max_kl):
    """The factor on a step whose measured KL is ``kl`` that brings it within ``max_kl`` (near
    the old policy the KL grows as the step's square); 1 when it is within already."""
    return jnp.minimum(1.0, jnp.sqrt(max_kl / jnp.maximum(kl, 1e-12)))


def gae(rewards, values, next_values, terminations, dones, gamma, lam):
    """Generalised advantage estimates over a (T, N) rollout, reset at episode ends.

    ``next_values`` are the values of each step's successor (the terminal observation's where
    an episode ended), so a time-limit truncation bootstraps and a termination does not.
    """

    def backward(carry, x):
        r, v, nv, term, done = x
        delta = r + gamma * nv * (1.0 - term) - v
        carry = delta + gamma * lam * (1.0 - done) * carry
        return carry, carry

    _, adv = jax.lax.scan(
        backward,
        jnp.zeros_like(rewards[0]),
        (rewards, values, next_values, terminations, dones),
        reverse=True,
    )
    return adv, adv + values


def normalize(x):
    return (x - x.mean()) / (x.std() + 1e-8)


class OnPolicy:
    """Rollouts, advantages, networks and export; subclasses define ``init_opt`` and ``learn``.

    ``learn(params, opt_state, batch, hyper, key, updates)`` gets ``params = (policy, value,
    log_std)`` and the flattened batch (``obs`` normalized, ``action``, ``log_prob``, ``mean``,
    ``value``, ``advantage``, ``target``) and returns new params, opt state and scalar metrics.
    """

    name = ""
    Config = OnPolicyConfig

    def __init__(self, env, config):
        self.env = env
        self.cfg = validate(config, what=f"{self.name} config")
        self.obs_dim = obs_size(env)
        self.act_dim = env.action_size
        self.policy_net = MLP(config.hidden, self.act_dim, config.activation, output_scale=0.01)
        self.value_net = MLP(config.hidden, 1, config.activation, output_scale=1.0)
        self.steps_per_chunk = config.steps_per_update * config.updates_per_chunk

    def init_opt(self, params, hyper):
        raise NotImplementedError

    def learn(self, params, opt_state, batch, hyper, key, updates, in_chunk):
        """One update from ``batch``. ``updates`` counts this seed's updates so far (batched
        under the seeds' vmap); ``in_chunk`` is the update's index in its chunk, the same for
        every seed, so a ``lax.cond`` on it stays a branch under vmap instead of a select
        that evaluates both sides."""
        raise NotImplementedError

    def schedule(self, base, steps_per_update: int = 1):
        """``base`` as a learning rate: decayed linearly to 0 over the run, or constant."""
        cfg = self.cfg
        return learning_rate(base, cfg.lr_schedule, cfg.total_updates * steps_per_update)

    def advantages(self, adv):
        return normalize(adv) if self.cfg.normalize_advantages else adv

    def policy_kl(self, old, new, batch):
        """Mean KL(old policy || new policy) over the batch's observations (``old`` the params
        that collected it, whose means the batch holds)."""
        mean = self.policy_net.apply(new[0], batch["obs"])
        return jnp.mean(gaussian_kl(batch["mean"], old[2], mean, new[2]))

    def actor_critic_loss(self, params, batch, hyper):
        """A2C's and ACKTR's joint loss on a whole rollout: the policy gradient
        ``-log π(a|s) · A`` plus ``vf_coef`` × the value MSE minus ``ent_coef`` × the entropy
        (plus ``bound_coef`` × ``bound_penalty``)."""
        policy, value, log_std = params
        mean = self.policy_net.apply(policy, batch["obs"])
        log_prob = gaussian_log_prob(batch["action"], mean, log_std)
        policy_loss = -jnp.mean(log_prob * self.advantages(batch["advantage"]))
        v = self.value_net.apply(value, batch["obs"])[..., 0]
        value_loss = jnp.mean((batch["target"] - v) ** 2)
        entropy = gaussian_entropy(log_std)
        total = policy_loss + hyper["vf_coef"] * value_loss - hyper["ent_coef"] * entropy
        metrics = {"policy_loss": policy_loss, "value_loss": value_loss, "entropy": entropy}
        return with_bound_penalty(total, metrics, mean, self.cfg.bound_coef)

    def init(self, key, hyper) -> OnPolicyState:
        k_pi, k_v, k_env, key = jax.random.split(key, 4)
        dummy = jnp.zeros((self.obs_dim,))
        policy = self.policy_net.init(k_pi, dummy)
        value = self.value_net.init(k_v, dummy)
        log_std = jnp.full((self.act_dim,), hyper["init_log_std"], dtype=jnp.float32)
        opt_state = self.init_opt((policy, value, log_std), hyper)
        env_state = jax.vmap(self.env.reset)(jax.random.split(k_env, self.cfg.num_envs))
        return OnPolicyState(
            policy,
            value,
            log_std,
            opt_state,
            RunningStats.create(self.obs_dim),
            env_state,
            key,
            jnp.int32(0),
            jnp.float32(0),
        )

    def _normalize(self, stats: RunningStats, obs):
        return stats.normalize(obs) if self.cfg.normalize_obs else obs

    def policy_mean(self, state: OnPolicyState, obs) -> jax.Array:
        """The Gaussian's mean for raw observations, before the env's clip to [-1, 1]."""
        return self.policy_net.apply(
            state.policy, self._normalize(state.obs_stats, policy_input(self.env, obs))
        )

    def act(self, state: OnPolicyState, obs) -> jax.Array:
        """Deterministic action(s) for raw observations."""
        return jnp.clip(self.policy_mean(state, obs), -1.0, 1.0)

    def sample_act(self, state: OnPolicyState, obs, key, hyper) -> jax.Array:
        """Action(s) drawn from the policy's Gaussian for raw observations, clipped to [-1, 1]
        as the env clips: the stochastic evaluation's policy."""
        mean = self.policy_mean(state, obs)
        noise = jax.random.normal(key, mean.shape)
        return jnp.clip(mean + jnp.exp(state.log_std) * noise, -1.0, 1.0)

    def _rollout(self, state: OnPolicyState, hyper):
        def step(carry, _):
            env_state, key = carry
            key, k_act = jax.random.split(key)
            obs = policy_input(self.env, env_state.obs)
            x = self._normalize(state.obs_stats, obs)
            mean = self.policy_net.apply(state.policy, x)
            action = mean + jnp.exp(state.log_std) * jax.random.normal(k_act, mean.shape)
            next_state = jax.vmap(self.env.step)(env_state, action)
            info = next_state.info
            final_x = self._normalize(state.obs_stats, policy_input(self.env, info["final_obs"]))
            out = {
                "raw_obs": obs,
                "obs": x,
                "action": action,
                "mean": mean,
                "log_prob": gaussian_log_prob(action, mean, state.log_std),
                "value": self.value_net.apply(state.value, x)[..., 0],
                "next_value": self.value_net.apply(state.value, final_x)[..., 0],
                "reward": next_state.reward * hyper["reward_scale"],
                "done": next_state.done,
                "termination": next_state.done * (1 - info["truncation"]),
                "final": info["final"],
            }
            return (next_state, key), out

        (env_state, key), traj = jax.lax.scan(
            step, (state.env_state, state.key), None, length=self.cfg.rollout_len
        )
        return env_state, key, traj

    def _collect(self, state: OnPolicyState, hyper):
        """A rollout from ``state`` and its flattened batch for ``learn`` (with advantages and
        value targets)."""
        env_state, key, traj = self._rollout(state, hyper)
        adv, target = gae(
            traj["reward"],
            traj["value"],
            traj["next_value"],
            traj["termination"],
            traj["done"],
            hyper["gamma"],
            hyper["gae_lambda"],
        )
        batch = {k: traj[k] for k in ("obs", "action", "mean", "log_prob", "value")}
        batch["advantage"], batch["target"] = adv, target
        batch = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), batch)
        return env_state, key, traj, batch

    def _update(self, state: OnPolicyState, hyper, in_chunk):
        env_state, key, traj, batch = self._collect(state, hyper)
        key, k_learn = jax.random.split(key)
        params = (state.policy, state.value, state.log_std)
        (policy, value, log_std), opt_state, metrics = self.learn(
            params, state.opt_state, batch, hyper, k_learn, state.updates, in_chunk
        )
        obs_stats = (
            state.obs_stats.update(traj["raw_obs"]) if self.cfg.normalize_obs else state.obs_stats
        )
        new_state = state.replace(
            policy=policy,
            value=value,
            log_std=log_std,
            opt_state=opt_state,
            obs_stats=obs_stats,
            env_state=env_state,
            key=key,
            updates=state.updates + 1,
            env_steps=state.env_steps + self.cfg.steps_per_update,
        )
        metrics = dict(metrics, log_std=log_std.mean())
        metrics.update(episode_stats(traj["done"], traj["final"]))
        return new_state, metrics

    def chunk(self, state: OnPolicyState, hyper):
        """``updates_per_chunk`` updates; metrics averaged over them (episodes weighted)."""
        state, metrics = jax.lax.scan(
            lambda s, i: self._update(s, hyper, i), state, jnp.arange(self.cfg.updates_per_chunk)
        )
        return state, summarise_chunk(metrics)

    def export(self, state: OnPolicyState) -> PolicyExport:
        layers = [(np.asarray(w), np.asarray(b)) for w, b in mlp_layers(state.policy)]
        return PolicyExport(
            layers,
            np.asarray(state.obs_stats.mean),
            np.asarray(state.obs_stats.var),
            self.cfg.normalize_obs,
            self.cfg.activation,
            "clip",
        )
