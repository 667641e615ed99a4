"""ACKTR (Wu et al. 2017): the on-policy core plus a K-FAC natural-gradient actor-critic step.

The actor-critic loss (policy gradient + ``vf_coef`` × value MSE − entropy bonus) is
preconditioned layer by layer with ``train.kfac``: the actor's Fisher from actions sampled from
the policy, the critic's from a unit-variance Gaussian around its prediction, both as running
Kronecker factors (decay ``stats_decay``) whose damped inverses are refreshed every
``inverse_every`` updates. The log-std, not a dense layer, uses its exact Fisher (2 per
dimension). The step size is the learning rate, shrunk so the step's predicted KL is at most
``max_kl`` (the trust region), and applied through momentum as in the reference code; the
applied step is then shrunk again if the policy's KL measured on the batch exceeds ``max_kl``
(the quadratic model can underestimate it; without this check seeds diverged).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from hardware.validation import at_least, divides, fraction, option, positive
from train import kfac
from train.networks import mlp_layers
from train.onpolicy import (
    OnPolicy,
    OnPolicyConfig,
    gaussian_log_prob,
    kl_shrink,
)


@dataclass
class ACKTRConfig(OnPolicyConfig):
    """ACKTR settings (the reference implementation's defaults where they apply)."""

    rollout_len: int = 20
    learning_rate: float = 0.25
    max_kl: float = option(0.001, positive())
    damping: float = option(0.01, positive())
    stats_decay: float = option(0.95, fraction(high_open=True))
    momentum: float = option(0.9, fraction(high_open=True))
    vf_coef: float = option(0.5, at_least(0))
    ent_coef: float = option(0.0, at_least(0))
    inverse_every: int = option(10, at_least(1))
    inverse_iters: int = option(30, at_least(1))

    DYNAMIC = OnPolicyConfig.DYNAMIC + (
        "max_kl",
        "damping",
        "stats_decay",
        "momentum",
        "vf_coef",
        "ent_coef",
    )
    TOGETHER = (
        divides(
            "inverse_every",
            "updates_per_chunk",
            why="(K-FAC's inverses are refreshed at fixed updates of a chunk)",
        ),
    )


def layer_names(params: dict) -> list[str]:
    """An ``MLP``'s dense layer names in forward order (as ``train.networks.mlp_layers``)."""
    n_hidden = sum(1 for k in params["params"] if k.startswith("hidden_"))
    return [f"hidden_{i}" for i in range(n_hidden)] + ["output"]


class ACKTR(OnPolicy):
    name = "acktr"
    Config = ACKTRConfig

    def init_opt(self, params, hyper):
        policy, value, _ = params

        def zero_factors(net_params):
            # per dense layer: (inputs with a bias column)², (pre-activation gradients)²
            return [
                (jnp.zeros((w.shape[0] + 1,) * 2), jnp.zeros((w.shape[1],) * 2))
                for w, _ in mlp_layers(net_params)
            ]

        factors = {"policy": zero_factors(policy), "value": zero_factors(value)}
        return {
            "factors": factors,
            "inverses": factors,
            "velocity": jax.tree.map(jnp.zeros_like, params),
        }

    def batch_factors(self, params, obs, key):
        """K-FAC factors of this batch for the actor's and the critic's layers."""
        policy, value, log_std = params
        k_pi, k_v = jax.random.split(key)
        noise_pi = jax.random.normal(k_pi, (obs.shape[0], self.act_dim))
        noise_v = jax.random.normal(k_v, (obs.shape[0], 1))

        def policy_log_lik(mean):
            sample = jax.lax.stop_gradient(mean + jnp.exp(log_std) * noise_pi)
            return gaussian_log_prob(sample, mean, log_std)

        def value_log_lik(v):
            return -0.5 * jnp.sum((jax.lax.stop_gradient(v + noise_v) - v) ** 2, -1)

        act = self.cfg.activation
        return {
            "policy": kfac.layer_factors(mlp_layers(policy), obs, act, policy_log_lik),
            "value": kfac.layer_factors(mlp_layers(value), obs, act, value_log_lik),
        }

    def natural_gradient(self, grads, inverses, damping):
        policy, value, log_std = grads

        def net(g, inv):
            p = g["params"]
            out = {}
            for name, (a_inv, g_inv) in zip(layer_names(g), inv, strict=True):
                kernel, bias = kfac.precondition(p[name]["kernel"], p[name]["bias"], a_inv, g_inv)
                out[name] = {"kernel": kernel, "bias": bias}
            return {"params": out}

        return (
            net(policy, inverses["policy"]),
            net(value, inverses["value"]),
            log_std / (2.0 + damping),
        )

    def learn(self, params, opt_state, batch, hyper, key, updates, in_chunk):
        cfg = self.cfg
        grads, metrics = jax.grad(self.actor_critic_loss, has_aux=True)(params, batch, hyper)
        fresh = self.batch_factors(params, batch["obs"], key)
        decay = jnp.minimum(hyper["stats_decay"], updates / (updates + 1.0))
        factors = jax.tree.map(
            lambda old, new: decay * old + (1 - decay) * new, opt_state["factors"], fresh
        )
        # chunks start at multiples of inverse_every (checked), so this is the run's schedule
        inverses = jax.lax.cond(
            in_chunk % cfg.inverse_every == 0,
            lambda: jax.tree.map(
                lambda ag: kfac.damped_inverses(*ag, hyper["damping"], cfg.inverse_iters),
                factors,
                is_leaf=lambda x: isinstance(x, tuple),
            ),
            lambda: opt_state["inverses"],
        )
        natural = self.natural_gradient(grads, inverses, hyper["damping"])
        dot = sum(jax.tree.leaves(jax.tree.map(jnp.vdot, natural, grads)))
        schedule = self.schedule(hyper["learning_rate"])
        lr = schedule(updates) if callable(schedule) else schedule
        rate = kfac.kl_scaled_rate(dot, lr, hyper["max_kl"])
        m = hyper["momentum"]
        velocity = jax.tree.map(
            lambda v, n: m * v + (1 - m) * rate * n, opt_state["velocity"], natural
        )
        # the K-FAC model can underestimate the KL: shrink the step to max_kl measured
        kl = self.policy_kl(params, jax.tree.map(lambda p, v: p - v, params, velocity), batch)
        shrink = kl_shrink(kl, hyper["max_kl"])
        velocity = jax.tree.map(lambda v: shrink * v, velocity)
        params = jax.tree.map(lambda p, v: p - v, params, velocity)
        metrics.update(step_size=rate, predicted_kl=0.5 * rate**2 * dot, kl=kl, shrink=shrink)
        return params, {"factors": factors, "inverses": inverses, "velocity": velocity}, metrics
