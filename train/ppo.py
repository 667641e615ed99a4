"""Proximal Policy Optimisation on the batched JAX reacher (one seed; vmapped by the runner).

One chunk = ``updates_per_chunk`` PPO updates in a ``lax.scan``; each update rolls out
``rollout_len`` steps of ``num_envs`` envs, computes GAE (bootstrapping through time-limit
truncation from the terminal observation), then runs ``epochs`` × ``minibatches`` clipped-
objective steps. Actions: a Gaussian with state-independent log-std, clipped to [-1, 1] by
the env; the deterministic action is the clipped mean.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from train.common import (
    AlgoConfig,
    PolicyExport,
    episode_stats,
    flatten_obs,
    obs_size,
    summarise_chunk,
)
from train.networks import MLP, mlp_layers
from train.normalization import RunningStats


@dataclass
class PPOConfig(AlgoConfig):
    """PPO settings. Static fields shape the program; ``DYNAMIC`` ones can differ per seed."""

    num_envs: int = 128
    rollout_len: int = 32
    minibatches: int = 4
    epochs: int = 4
    updates_per_chunk: int = 10
    hidden: tuple[int, ...] = (64, 64)
    activation: str = "tanh"
    normalize_obs: bool = True
    normalize_advantages: bool = True
    clip_value: bool = True
    lr_schedule: str = "linear"  # "linear" | "constant"
    total_updates: int = 0  # filled in by the runner from total_steps (for the schedule)
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    vf_coef: float = 0.5
    ent_coef: float = 0.0
    max_grad_norm: float = 0.5
    init_log_std: float = -0.5
    reward_scale: float = 1.0

    DYNAMIC = (
        "learning_rate",
        "gamma",
        "gae_lambda",
        "clip_eps",
        "vf_coef",
        "ent_coef",
        "max_grad_norm",
        "init_log_std",
        "reward_scale",
    )

    @property
    def steps_per_update(self) -> int:
        return self.num_envs * self.rollout_len

    def with_budget(self, total_steps: int) -> PPOConfig:
        """This config with the learning-rate schedule spanning ``total_steps`` env steps."""
        return dataclasses.replace(self, total_updates=-(-total_steps // self.steps_per_update))


@struct.dataclass
class PPOState:
    policy: dict
    value: dict
    log_std: jax.Array
    opt_state: optax.OptState
    obs_stats: RunningStats
    env_state: object
    key: jax.Array
    updates: jax.Array
    env_steps: jax.Array


def gaussian_log_prob(x, mean, log_std):
    return jnp.sum(
        -0.5 * ((x - mean) / jnp.exp(log_std)) ** 2 - log_std - 0.5 * jnp.log(2 * jnp.pi), -1
    )


def gae(rewards, values, next_values, terminations, dones, gamma, lam):
    """Generalised advantage estimates over a (T, N) rollout, reset at episode ends."""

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


def make_losses(policy_net: MLP, value_net: MLP, clip_value: bool):
    """The PPO loss as a pure function of (params, batch, hyper)."""

    def loss_fn(params, batch, hyper):
        policy, value, log_std = params
        obs = batch["obs"]
        mean = policy_net.apply(policy, obs)
        log_prob = gaussian_log_prob(batch["action"], mean, log_std)
        ratio = jnp.exp(log_prob - batch["log_prob"])
        adv = batch["advantage"]
        clipped = jnp.clip(ratio, 1 - hyper["clip_eps"], 1 + hyper["clip_eps"])
        policy_loss = -jnp.mean(jnp.minimum(ratio * adv, clipped * adv))
        v = value_net.apply(value, obs)[..., 0]
        v_loss = (v - batch["target"]) ** 2
        if clip_value:
            v_clip = batch["value"] + jnp.clip(
                v - batch["value"], -hyper["clip_eps"], hyper["clip_eps"]
            )
            v_loss = jnp.maximum(v_loss, (v_clip - batch["target"]) ** 2)
        value_loss = 0.5 * jnp.mean(v_loss)
        entropy = jnp.sum(log_std + 0.5 * jnp.log(2 * jnp.pi * jnp.e)) * jnp.ones(())
        total = policy_loss + hyper["vf_coef"] * value_loss - hyper["ent_coef"] * entropy
        approx_kl = jnp.mean(batch["log_prob"] - log_prob)
        return total, {
            "policy_loss": policy_loss,
            "value_loss": value_loss,
            "entropy": entropy,
            "approx_kl": approx_kl,
        }

    return loss_fn


class PPO:
    """PPO trainer implementing ``train.common.Trainer`` for one seed."""

    name = "ppo"
    Config = PPOConfig

    def __init__(self, env, config: PPOConfig):
        self.env = env
        self.cfg = config
        self.obs_dim = obs_size(env)
        self.act_dim = env.action_size
        self.policy_net = MLP(config.hidden, self.act_dim, config.activation, output_scale=0.01)
        self.value_net = MLP(config.hidden, 1, config.activation, output_scale=1.0)
        self.loss_fn = make_losses(self.policy_net, self.value_net, config.clip_value)
        self.steps_per_chunk = config.steps_per_update * config.updates_per_chunk
        batch = config.steps_per_update
        if batch % config.minibatches:
            raise ValueError(
                f"num_envs*rollout_len={batch} must divide by minibatches={config.minibatches}"
            )

    def _optimiser(self, hyper):
        cfg = self.cfg
        if cfg.lr_schedule == "linear" and cfg.total_updates > 0:
            steps = cfg.total_updates * cfg.epochs * cfg.minibatches
            lr = optax.linear_schedule(hyper["learning_rate"], 0.0, steps)
        else:
            lr = hyper["learning_rate"]
        return optax.chain(
            optax.clip_by_global_norm(hyper["max_grad_norm"]), optax.adam(lr, eps=1e-5)
        )

    def init(self, key, hyper) -> PPOState:
        k_pi, k_v, k_env, key = jax.random.split(key, 4)
        dummy = jnp.zeros((self.obs_dim,))
        policy = self.policy_net.init(k_pi, dummy)
        value = self.value_net.init(k_v, dummy)
        log_std = jnp.full((self.act_dim,), hyper["init_log_std"], dtype=jnp.float32)
        opt_state = self._optimiser(hyper).init((policy, value, log_std))
        env_state = jax.vmap(self.env.reset)(jax.random.split(k_env, self.cfg.num_envs))
        return PPOState(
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

    def _normalise(self, stats: RunningStats, obs):
        return stats.normalise(obs) if self.cfg.normalize_obs else obs

    def act(self, state: PPOState, obs) -> jax.Array:
        """Deterministic action(s) for raw observations."""
        x = self._normalise(state.obs_stats, flatten_obs(obs))
        return jnp.clip(self.policy_net.apply(state.policy, x), -1.0, 1.0)

    def _rollout(self, state: PPOState, hyper):
        def step(carry, _):
            env_state, key = carry
            key, k_act = jax.random.split(key)
            obs = flatten_obs(env_state.obs)
            x = self._normalise(state.obs_stats, obs)
            mean = self.policy_net.apply(state.policy, x)
            action = mean + jnp.exp(state.log_std) * jax.random.normal(k_act, mean.shape)
            log_prob = gaussian_log_prob(action, mean, state.log_std)
            value = self.value_net.apply(state.value, x)[..., 0]
            next_state = jax.vmap(self.env.step)(env_state, action)
            info = next_state.info
            final_x = self._normalise(state.obs_stats, flatten_obs(info["final_obs"]))
            next_value = self.value_net.apply(state.value, final_x)[..., 0]
            out = {
                "raw_obs": obs,
                "obs": x,
                "action": action,
                "log_prob": log_prob,
                "value": value,
                "next_value": next_value,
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

    def _update(self, state: PPOState, hyper):
        cfg = self.cfg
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
        batch = {k: traj[k] for k in ("obs", "action", "log_prob", "value")}
        batch["advantage"], batch["target"] = adv, target
        batch = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), batch)
        optimiser = self._optimiser(hyper)

        def minibatch_step(carry, mb):
            params, opt_state = carry
            if cfg.normalize_advantages:
                a = mb["advantage"]
                mb = {**mb, "advantage": (a - a.mean()) / (a.std() + 1e-8)}
            grads, info = jax.grad(self.loss_fn, has_aux=True)(params, mb, hyper)
            updates, opt_state = optimiser.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), info

        def epoch(carry, k):
            perm = jax.random.permutation(k, cfg.steps_per_update)
            shuffled = jax.tree.map(
                lambda x: x[perm].reshape((cfg.minibatches, -1) + x.shape[1:]), batch
            )
            return jax.lax.scan(minibatch_step, carry, shuffled)

        key, k_epochs = jax.random.split(key)
        params = (state.policy, state.value, state.log_std)
        (params, opt_state), losses = jax.lax.scan(
            epoch, (params, state.opt_state), jax.random.split(k_epochs, cfg.epochs)
        )
        obs_stats = (
            state.obs_stats.update(traj["raw_obs"]) if cfg.normalize_obs else state.obs_stats
        )
        policy, value, log_std = params
        new_state = state.replace(
            policy=policy,
            value=value,
            log_std=log_std,
            opt_state=opt_state,
            obs_stats=obs_stats,
            env_state=env_state,
            key=key,
            updates=state.updates + 1,
            env_steps=state.env_steps + cfg.steps_per_update,
        )
        metrics = {k: v.mean() for k, v in losses.items()}
        metrics.update(episode_stats(traj["done"], traj["final"]))
        return new_state, metrics

    def chunk(self, state: PPOState, hyper):
        """``updates_per_chunk`` updates; metrics averaged over them (episodes weighted)."""
        state, metrics = jax.lax.scan(
            lambda s, _: self._update(s, hyper), state, None, length=self.cfg.updates_per_chunk
        )
        return state, summarise_chunk(metrics)

    def export(self, state: PPOState) -> PolicyExport:
        layers = [(np.asarray(w), np.asarray(b)) for w, b in mlp_layers(state.policy)]
        return PolicyExport(
            layers,
            np.asarray(state.obs_stats.mean),
            np.asarray(state.obs_stats.var),
            self.cfg.normalize_obs,
            self.cfg.activation,
            "clip",
        )
