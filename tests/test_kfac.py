"""K-FAC (train.kfac): exact on a linear Gaussian layer, damping and the KL step size by hand."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from train import kfac
from train.networks import MLP, mlp_layers
from train.onpolicy import gaussian_log_prob


def test_forward_matches_the_flax_mlp():
    net = MLP((8, 8), 3, "tanh")
    x = jax.random.normal(jax.random.PRNGKey(0), (5, 4))
    params = net.init(jax.random.PRNGKey(1), x[0])
    out, inputs = kfac.forward(mlp_layers(params), x, "tanh")
    np.testing.assert_allclose(np.asarray(out), np.asarray(net.apply(params, x)), atol=1e-6)
    assert [a.shape for a in inputs] == [(5, 4), (5, 8), (5, 8)]


def test_linear_gaussian_layer_natural_gradient_matches_the_dense_fisher():
    """For ``y ~ N(ã W̃, σ² I)`` the Fisher is exactly ``E[ããᵀ] ⊗ I/σ²``: K-FAC's only error is
    the sampling of ``G`` (N = 40 000 samples: about 1 %; we allow 4 %)."""
    n, d_in, d_out, log_std = 40_000, 3, 2, jnp.log(0.5)
    k_x, k_w, k_s, k_g = jax.random.split(jax.random.PRNGKey(0), 4)
    x = jax.random.normal(k_x, (n, d_in)) * jnp.array([1.0, 0.5, 2.0]) + 0.3
    w = jax.random.normal(k_w, (d_in, d_out))
    b = jnp.zeros(d_out)
    noise = jax.random.normal(k_s, (n, d_out))

    def sampled_log_lik(mean):
        sample = jax.lax.stop_gradient(mean + jnp.exp(log_std) * noise)
        return gaussian_log_prob(sample, mean, jnp.full(d_out, log_std))

    ((a, g),) = kfac.layer_factors([(w, b)], x, "tanh", sampled_log_lik)
    grad = jax.random.normal(k_g, (d_in + 1, d_out))  # any gradient of [W; b]
    damping = 1e-8
    a_inv, g_inv = kfac.damped_inverses(a, g, damping, iters=60)
    nat_w, nat_b = kfac.precondition(grad[:-1], grad[-1], a_inv, g_inv)
    natural = np.concatenate([np.asarray(nat_w), np.asarray(nat_b)[None]])

    # dense Fisher by brute force: E[Jᵀ J] / σ² over the inputs, J = d mean / d vec([W; b])
    def mean_of(flat, xi):
        return jnp.append(xi, 1.0) @ flat.reshape(d_in + 1, d_out)

    jac = np.asarray(jax.vmap(jax.jacobian(mean_of), in_axes=(None, 0))(grad.ravel(), x))
    fisher = np.einsum("nij,nik->jk", jac, jac, dtype=np.float64) / n / np.exp(2 * log_std)
    exact = np.linalg.solve(fisher, np.asarray(grad, np.float64).ravel()).reshape(d_in + 1, d_out)
    np.testing.assert_allclose(natural, exact, rtol=0, atol=0.04 * np.abs(exact).max())
    np.testing.assert_allclose(np.asarray(g), 4 * np.eye(d_out), atol=0.1)  # G ≈ I/σ²


def test_damping_by_hand():
    """A = diag(4, 1) (one input + bias), G = [0.25], λ = 0.01: π = √((5/2) / 0.25) = √10,
    so A gets + √10 · 0.1 and G + 0.1 / √10."""
    a, g = jnp.diag(jnp.array([4.0, 1.0])), jnp.array([[0.25]])
    a_inv, g_inv = kfac.damped_inverses(a, g, 0.01)
    pi = np.sqrt(10.0)
    np.testing.assert_allclose(np.diag(a_inv), 1 / (np.array([4.0, 1.0]) + 0.1 * pi), rtol=1e-5)
    np.testing.assert_allclose(g_inv, [[1 / (0.25 + 0.1 / pi)]], rtol=1e-5)
    kernel, bias = kfac.precondition(jnp.array([[1.0]]), jnp.array([2.0]), a_inv, g_inv)
    g_damped = 0.25 + 0.1 / pi
    np.testing.assert_allclose(kernel, [[1 / (4 + 0.1 * pi) / g_damped]], rtol=1e-5)
    np.testing.assert_allclose(bias, [2 / (1 + 0.1 * pi) / g_damped], rtol=1e-5)


def test_kl_rescaling_by_hand():
    """ΔᵀFΔ = 8, max_kl = 0.001: η = √(2 · 0.001 / 8) = 0.0158 < lr 0.25, and the predicted
    KL ½ η² · 8 is exactly max_kl; a small step keeps the learning rate."""
    rate = float(kfac.kl_scaled_rate(8.0, 0.25, 0.001))
    assert abs(rate - np.sqrt(0.002 / 8)) < 1e-7
    assert abs(0.5 * rate**2 * 8 - 0.001) < 1e-9
    assert float(kfac.kl_scaled_rate(1e-3, 0.25, 0.001)) == 0.25


def test_newton_schulz_inverse_of_an_ill_conditioned_matrix():
    q, _ = np.linalg.qr(np.random.default_rng(0).normal(size=(20, 20)))
    m = (q * np.logspace(-3, 1, 20)) @ q.T  # condition number 1e4
    inv = np.asarray(kfac.spd_inverse(jnp.asarray(m, jnp.float32), iters=30))
    exact = np.linalg.inv(m)
    assert np.abs(inv - exact).max() < 1e-3 * np.abs(exact).max()
