"""Kronecker-factored approximate curvature (K-FAC) for MLPs, as ACKTR uses it (Wu et al. 2017).

For a dense layer ``s = a W + b`` the Fisher block of ``[W; b]`` is approximated by ``A ⊗ G``:
``A = E[ã ãᵀ]`` of the layer input with a 1 appended (the bias) and ``G = E[g gᵀ]`` of the
gradient ``g`` of the log-likelihood of outputs *sampled from the model* with respect to the
pre-activation ``s``. The natural gradient of the layer is then ``A⁻¹ ∇ G⁻¹``. Factored
Tikhonov damping (Martens & Grosse 2015) adds ``π√λ`` to ``A`` and ``√λ/π`` to ``G``, ``π``
balancing their mean eigenvalues. Inverses use Newton–Schulz iterations (matrix products only:
the CPU LAPACK kernels deadlock when batched over seeds on a small thread pool, see
``train.common.init_batch``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_reach.activations import jax_activation


def forward(layers, x, activation: str, taps=None):
    """An ``MLP``'s output for (kernel, bias) ``layers``; ``taps`` are added to each layer's
    pre-activation (zeros: their gradient is the pre-activation gradient). Also returns each
    layer's input."""
    act = jax_activation(activation)
    inputs = []
    for i, (w, b) in enumerate(layers):
        inputs.append(x)
        s = x @ w + b + (0.0 if taps is None else taps[i])
        x = act(s) if i < len(layers) - 1 else s
    return x, inputs


def layer_factors(layers, x, activation: str, sampled_log_lik):
    """This batch's ``(A, G)`` per layer. ``sampled_log_lik(output)`` is the per-sample
    log-likelihood of targets drawn from the model at ``stop_gradient(output)``."""
    n = x.shape[0]
    taps = [jnp.zeros((n, w.shape[1])) for w, _ in layers]

    def total(taps):
        out, inputs = forward(layers, x, activation, taps)
        return sampled_log_lik(out).sum(), inputs

    grads, inputs = jax.grad(total, has_aux=True)(taps)
    factors = []
    for a, g in zip(inputs, grads, strict=True):
        a = jnp.concatenate([a, jnp.ones((n, 1), a.dtype)], axis=-1)
        factors.append((a.T @ a / n, g.T @ g / n))
    return factors


def spd_inverse(m, iters: int = 30):
    """Inverse of a symmetric positive-definite matrix by Newton–Schulz: ``X ← X (2I − M X)``
    from ``X₀ = I / ‖M‖∞`` (so ``‖I − M X₀‖ < 1``), converging quadratically; symmetrised
    every iteration, which keeps float32 rounding from growing (condition numbers to ~1e4)."""
    eye = jnp.eye(m.shape[0], dtype=m.dtype)

    def step(_, x):
        x = x @ (2 * eye - m @ x)
        return 0.5 * (x + x.T)

    return jax.lax.fori_loop(0, iters, step, eye / jnp.max(jnp.sum(jnp.abs(m), axis=1)))


def damped_inverses(a, g, damping, iters: int = 30):
    """``((A + π√λ I)⁻¹, (G + √λ/π I)⁻¹)`` with ``π² = (tr A / dim A) / (tr G / dim G)``."""
    mean_a = jnp.maximum(jnp.trace(a) / a.shape[0], 1e-12)
    mean_g = jnp.maximum(jnp.trace(g) / g.shape[0], 1e-12)
    pi = jnp.sqrt(mean_a / mean_g)
    root = jnp.sqrt(damping)
    a_inv = spd_inverse(a + pi * root * jnp.eye(a.shape[0]), iters)
    g_inv = spd_inverse(g + root / pi * jnp.eye(g.shape[0]), iters)
    return a_inv, g_inv


def precondition(kernel_grad, bias_grad, a_inv, g_inv):
    """The layer's natural gradient ``A⁻¹ [∇W; ∇b] G⁻¹``, split back into kernel and bias."""
    full = jnp.concatenate([kernel_grad, bias_grad[None]], axis=0)
    natural = a_inv @ full @ g_inv
    return natural[:-1], natural[-1]


def kl_scaled_rate(natural_dot_grad, learning_rate, max_kl):
    """The step size ``η = min(lr, √(2 max_kl / Δᵀ F Δ))`` for the natural step ``Δ``, so the
    quadratic model's KL ``½ η² ΔᵀFΔ`` stays within ``max_kl``; ``ΔᵀFΔ = Δᵀ∇`` for ``Δ = F⁻¹∇``."""
    return jnp.minimum(learning_rate, jnp.sqrt(2 * max_kl / jnp.maximum(natural_dot_grad, 1e-12)))
