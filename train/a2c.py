"""Synchronous advantage actor-critic (A2C): the on-policy core plus one gradient step per rollout.

The loss is the policy gradient ``-log π(a|s) · A`` plus ``vf_coef`` × the value MSE minus an
entropy bonus, on the whole rollout at once; RMSprop as in Stable-Baselines (decay 0.99,
ε 1e-5) or Adam. With ``gae_lambda = 1`` the advantages are the n-step returns of the original.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import optax

from hardware.validation import at_least, one_of, option, positive
from train.onpolicy import OnPolicy, OnPolicyConfig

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
        return optax.apply_updates(params, steps), opt_state, metrics
