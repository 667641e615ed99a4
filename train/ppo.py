"""Proximal Policy Optimisation: the on-policy core (``train.onpolicy``) plus the clipped update.

Each update runs ``epochs`` passes over the rollout in ``minibatches`` shuffled minibatches of
the clipped surrogate, a (clipped) value loss and an entropy bonus, one Adam step each, with
advantages normalized per minibatch.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import optax

from hardware.validation import at_least, option, positive
from train.onpolicy import (
    OnPolicy,
    OnPolicyConfig,
    divides_rollout,
    gae,
    gaussian_entropy,
    gaussian_log_prob,
    with_bound_penalty,
)

__all__ = ["PPO", "PPOConfig", "gae"]


@dataclass
class PPOConfig(OnPolicyConfig):
    """PPO settings. Static fields shape the program; ``DYNAMIC`` ones can differ per seed."""

    minibatches: int = option(4, at_least(1))
    epochs: int = option(4, at_least(1))
    clip_value: bool = option(True)
    clip_eps: float = option(0.2, positive())
    vf_coef: float = option(0.5, at_least(0))
    ent_coef: float = option(0.0, at_least(0))
    max_grad_norm: float = option(0.5, positive())

    DYNAMIC = OnPolicyConfig.DYNAMIC + ("clip_eps", "vf_coef", "ent_coef", "max_grad_norm")
    TOGETHER = (divides_rollout("minibatches"),)


def make_loss(policy_net, value_net, clip_value: bool, bound_coef: float = 0.0):
    """The PPO loss as a pure function of (params, minibatch, hyper)."""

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
        entropy = gaussian_entropy(log_std)
        total = policy_loss + hyper["vf_coef"] * value_loss - hyper["ent_coef"] * entropy
        metrics = {
            "policy_loss": policy_loss,
            "value_loss": value_loss,
            "entropy": entropy,
            "approx_kl": jnp.mean(batch["log_prob"] - log_prob),
        }
        return with_bound_penalty(total, metrics, mean, bound_coef)

    return loss_fn


class PPO(OnPolicy):
    """PPO trainer implementing ``train.common.Trainer`` for one seed."""

    name = "ppo"
    Config = PPOConfig

    def __init__(self, env, config: PPOConfig):
        super().__init__(env, config)
        self.loss_fn = make_loss(
            self.policy_net, self.value_net, config.clip_value, config.bound_coef
        )

    def _optimiser(self, hyper):
        lr = self.schedule(hyper["learning_rate"], self.cfg.epochs * self.cfg.minibatches)
        return optax.chain(
            optax.clip_by_global_norm(hyper["max_grad_norm"]), optax.adam(lr, eps=1e-5)
        )

    def init_opt(self, params, hyper):
        return self._optimiser(hyper).init(params)

    def learn(self, params, opt_state, batch, hyper, key, updates, in_chunk):
        cfg = self.cfg
        optimiser = self._optimiser(hyper)

        def minibatch_step(carry, mb):
            params, opt_state = carry
            mb = {**mb, "advantage": self.advantages(mb["advantage"])}
            grads, info = jax.grad(self.loss_fn, has_aux=True)(params, mb, hyper)
            updates, opt_state = optimiser.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), info

        def epoch(carry, k):
            perm = jax.random.permutation(k, cfg.steps_per_update)
            shuffled = jax.tree.map(
                lambda x: x[perm].reshape((cfg.minibatches, -1) + x.shape[1:]), batch
            )
            return jax.lax.scan(minibatch_step, carry, shuffled)

        (params, opt_state), losses = jax.lax.scan(
            epoch, (params, opt_state), jax.random.split(key, cfg.epochs)
        )
        return params, opt_state, {k: v.mean() for k, v in losses.items()}
