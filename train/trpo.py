"""Trust Region Policy Optimisation: the on-policy core plus a natural-gradient policy step.

The policy (mean network and log-std) moves along ``x = F⁻¹ g``, found by conjugate gradient on
Fisher-vector products (the Hessian of the mean KL at the old policy, forward-over-reverse
autodiff, no dense Fisher), scaled so the quadratic model's KL is ``max_kl``, then shrunk by a
backtracking line search until the true mean KL is within ``max_kl`` and the surrogate improves
(no step if none does). The value network is regressed separately with Adam. Every piece is a
pure function of fixed-size arrays, so it jits and vmaps over seeds.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import optax
from jax.flatten_util import ravel_pytree

from hardware.validation import at_least, fraction, option, positive
from train.onpolicy import (
    OnPolicy,
    OnPolicyConfig,
    bound_penalty,
    divides_rollout,
    gaussian_kl,
    gaussian_log_prob,
)


@dataclass
class TRPOConfig(OnPolicyConfig):
    """TRPO settings (sb3-contrib's defaults; ``learning_rate`` is the value network's)."""

    rollout_len: int = 64
    learning_rate: float = 1e-3
    max_kl: float = option(0.01, positive())
    cg_iters: int = option(15, at_least(1))
    cg_damping: float = option(0.1, positive())
    line_search_steps: int = option(10, at_least(1))
    line_search_shrink: float = option(0.8, fraction(low_open=True, high_open=True))
    vf_epochs: int = option(10, at_least(1))
    vf_minibatches: int = option(4, at_least(1))

    DYNAMIC = OnPolicyConfig.DYNAMIC + ("max_kl", "cg_damping", "line_search_shrink")
    TOGETHER = (divides_rollout("vf_minibatches"),)


def conjugate_gradient(matvec, b, iters: int, tol: float = 1e-10):
    """Approximately solve ``A x = b`` for symmetric positive-definite ``A`` given as ``matvec``.

    A fixed number of iterations (jit-friendly); once the residual is below ``tol`` the
    iterate stops changing.
    """

    def body(_, carry):
        x, r, p, rr = carry
        active = rr > tol
        ap = matvec(p)
        alpha = jnp.where(active, rr / jnp.maximum(p @ ap, 1e-30), 0.0)
        x, r = x + alpha * p, r - alpha * ap
        rr_new = r @ r
        p = jnp.where(active, r + rr_new / jnp.maximum(rr, 1e-30) * p, p)
        return x, r, p, jnp.where(active, rr_new, rr)

    x, *_ = jax.lax.fori_loop(0, iters, body, (jnp.zeros_like(b), b, b, b @ b))
    return x


def fisher_vector_product(kl_fn, theta, damping):
    """``v -> (F + damping I) v`` with ``F`` the Hessian of ``kl_fn`` at ``theta`` (its minimum)."""
    grad_kl = jax.grad(kl_fn)

    def fvp(v):
        return jax.jvp(grad_kl, (theta,), (v,))[1] + damping * v

    return fvp


def line_search(theta, full_step, surrogate_fn, kl_fn, max_kl, shrink, steps: int):
    """The first of ``theta + shrink**i * full_step`` (i = 0..steps-1) whose KL is within
    ``max_kl`` and whose surrogate beats ``theta``'s; ``theta`` itself if none is.

    All candidates are evaluated at once (one vmapped pass), then the first accepted is taken.
    Returns the new parameters and the step fraction taken (0 when rejected).
    """
    fractions = shrink ** jnp.arange(steps, dtype=jnp.float32)
    candidates = theta + fractions[:, None] * full_step
    surrogate = jax.vmap(surrogate_fn)(candidates)
    kl = jax.vmap(kl_fn)(candidates)
    accepted = (kl <= max_kl) & (surrogate > surrogate_fn(theta))
    fraction = jnp.where(accepted.any(), fractions[jnp.argmax(accepted)], 0.0)
    return theta + fraction * full_step, fraction


def natural_step(surrogate_fn, kl_fn, theta, max_kl, damping, cg_iters: int):
    """The full natural-gradient step ``x sqrt(2 max_kl / xᵀFx)``, ``x`` ≈ ``F⁻¹ ∇surrogate``."""
    g = jax.grad(surrogate_fn)(theta)
    fvp = fisher_vector_product(kl_fn, theta, damping)
    x = conjugate_gradient(fvp, g, cg_iters)
    return x * jnp.sqrt(2 * max_kl / jnp.maximum(x @ fvp(x), 1e-12))


class TRPO(OnPolicy):
    name = "trpo"
    Config = TRPOConfig

    def _value_optimiser(self, hyper):
        cfg = self.cfg
        return optax.adam(self.schedule(hyper["learning_rate"], cfg.vf_epochs * cfg.vf_minibatches))

    def init_opt(self, params, hyper):
        return self._value_optimiser(hyper).init(params[1])

    def policy_step(self, policy, log_std, batch, hyper):
        """New (policy, log_std) after one natural-gradient step with line search."""
        theta, unravel = ravel_pytree((policy, log_std))
        adv = self.advantages(batch["advantage"])

        def surrogate(flat):
            p, ls = unravel(flat)
            mean = self.policy_net.apply(p, batch["obs"])
            log_prob = gaussian_log_prob(batch["action"], mean, ls)
            gain = jnp.mean(jnp.exp(log_prob - batch["log_prob"]) * adv)
            if self.cfg.bound_coef:
                gain = gain - self.cfg.bound_coef * bound_penalty(mean)
            return gain

        def kl(flat):
            p, ls = unravel(flat)
            mean = self.policy_net.apply(p, batch["obs"])
            return jnp.mean(gaussian_kl(batch["mean"], log_std, mean, ls))

        full = natural_step(
            surrogate, kl, theta, hyper["max_kl"], hyper["cg_damping"], self.cfg.cg_iters
        )
        new_theta, fraction = line_search(
            theta,
            full,
            surrogate,
            kl,
            hyper["max_kl"],
            hyper["line_search_shrink"],
            self.cfg.line_search_steps,
        )
        metrics = {
            "surrogate_gain": surrogate(new_theta) - surrogate(theta),
            "kl": kl(new_theta),
            "step_fraction": fraction,
        }
        return (*unravel(new_theta), metrics)

    def value_regression(self, value, opt_state, batch, hyper, key):
        cfg = self.cfg
        optimiser = self._value_optimiser(hyper)

        def loss(params, mb):
            v = self.value_net.apply(params, mb["obs"])[..., 0]
            return jnp.mean((v - mb["target"]) ** 2)

        def step(carry, mb):
            params, opt_state = carry
            value_loss, grads = jax.value_and_grad(loss)(params, mb)
            updates, opt_state = optimiser.update(grads, opt_state, params)
            return (optax.apply_updates(params, updates), opt_state), value_loss

        def epoch(carry, k):
            perm = jax.random.permutation(k, cfg.steps_per_update)
            shuffled = jax.tree.map(
                lambda x: x[perm].reshape((cfg.vf_minibatches, -1) + x.shape[1:]),
                {"obs": batch["obs"], "target": batch["target"]},
            )
            return jax.lax.scan(step, carry, shuffled)

        (value, opt_state), losses = jax.lax.scan(
            epoch, (value, opt_state), jax.random.split(key, cfg.vf_epochs)
        )
        return value, opt_state, losses.mean()

    def learn(self, params, opt_state, batch, hyper, key, updates, in_chunk):
        policy, value, log_std = params
        policy, log_std, metrics = self.policy_step(policy, log_std, batch, hyper)
        value, opt_state, value_loss = self.value_regression(value, opt_state, batch, hyper, key)
        return (policy, value, log_std), opt_state, dict(metrics, value_loss=value_loss)
