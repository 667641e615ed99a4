"""Synchronous advantage actor-critic (A2C): the on-policy core plus one gradient step per rollout.

The loss is the policy gradient ``-log π(a|s) · A`` plus ``vf_coef`` × the value MSE minus an
entropy bonus, on the whole rollout at once; RMSprop as in Stable-Baselines (decay 0.99,
ε 1e-5) or Adam. With ``gae_lambda = 1`` the advantages are the n-step returns of the original.
``max_kl`` (off by default) shrinks the policy's part of a step whose KL, measured on the
rollout, exceeds it: the trust region of ACKTR and TRPO on the plain gradient step.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import optax

from hardware.validation import at_least, one_of, option, positive
from train.onpolicy import OnPolicy, OnPolicyConfig, kl_shrink

OPTIMISERS = ("rmsprop", "adam")


@dataclass
class A2CConfig(OnPolicyConfig):
    """A2C settings (Stable-Baselines' defaults where the study's tuning left them)."""

    rollout_len: int = 5
    normalize_advantages: bool = False
    optimizer: str = option("rmsprop", one_of(*OPTIMISERS))
    learning_rate: float = 7e-4
    gae_lambda: float = 1.0
    vf_coef: float = option(0.5, at_least(0))
    ent_coef: float = option(0.0, at_least(0))
    max_grad_norm: float = option(0.5, positive())
    # the policy's KL per update, measured on the rollout, that a step is shrunk to (0: none)
    max_kl: float = option(0.0, at_least(0))

    DYNAMIC = OnPolicyConfig.DYNAMIC + ("vf_coef", "ent_coef", "max_grad_norm")


class A2C(OnPolicy):
    name = "a2c"
    Config = A2CConfig

    def _optimiser(self, hyper):
        lr = self.schedule(hyper["learning_rate"])
        step = (
            optax.rmsprop(lr, decay=0.99, eps=1e-5)
            if self.cfg.optimizer == "rmsprop"
            else optax.adam(lr, eps=1e-5)
        )
        return optax.chain(optax.clip_by_global_norm(hyper["max_grad_norm"]), step)

    def init_opt(self, params, hyper):
        return self._optimiser(hyper).init(params)

    def learn(self, params, opt_state, batch, hyper, key, updates, in_chunk):
        grads, metrics = jax.grad(self.actor_critic_loss, has_aux=True)(params, batch, hyper)
        steps, opt_state = self._optimiser(hyper).update(grads, opt_state, params)
        if self.cfg.max_kl:
            steps, metrics = self.within_kl(params, steps, batch, metrics)
        return optax.apply_updates(params, steps), opt_state, metrics

    def within_kl(self, params, steps, batch, metrics):
        """``steps`` with its policy and log-std parts shrunk so the policy's KL on the batch is
        at most ``max_kl`` (the value's part as it was); the unshrunk KL and the factor logged."""
        kl = self.policy_kl(params, optax.apply_updates(params, steps), batch)
        shrink = kl_shrink(kl, self.cfg.max_kl)
        policy, value, log_std = steps
        scaled = (jax.tree.map(lambda s: shrink * s, policy), value, shrink * log_std)
        return scaled, dict(metrics, kl=kl, shrink=shrink)
