"""TRPO's pieces: conjugate gradient on Fisher-vector products, and the KL-bounded line search."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from train.common import make_env
from train.networks import MLP
from train.onpolicy import gaussian_kl, gaussian_log_prob
from train.trpo import (
    TRPO,
    TRPOConfig,
    conjugate_gradient,
    fisher_vector_product,
    line_search,
    natural_step,
)

OBS, ACT, N = 3, 2, 64


def small_problem(seed=0, dtype=jnp.float32):
    """A (4,)-hidden Gaussian policy (28 parameters), a batch, its surrogate and mean KL."""
    k_net, k_obs, k_act, k_adv = jax.random.split(jax.random.PRNGKey(seed), 4)
    net = MLP((4,), ACT, "tanh", output_scale=1.0)
    obs = jax.random.normal(k_obs, (N, OBS), dtype)
    log_std = jnp.full(ACT, -0.5, dtype)
    params = jax.tree.map(lambda x: x.astype(dtype), net.init(k_net, obs[0]))
    theta, unravel = ravel_pytree((params, log_std))
    mean_old = net.apply(unravel(theta)[0], obs)
    action = mean_old + jnp.exp(log_std) * jax.random.normal(k_act, mean_old.shape, dtype)
    log_prob_old = gaussian_log_prob(action, mean_old, log_std)
    adv = jax.random.normal(k_adv, (N,), dtype)

    def surrogate(flat):
        p, ls = unravel(flat)
        log_prob = gaussian_log_prob(action, net.apply(p, obs), ls)
        return jnp.mean(jnp.exp(log_prob - log_prob_old) * adv)

    def kl(flat):
        p, ls = unravel(flat)
        return jnp.mean(gaussian_kl(mean_old, log_std, net.apply(p, obs), ls))

    return theta, surrogate, kl


def test_conjugate_gradient_solves_the_fisher_system_like_a_dense_solve():
    """In float64, so 1e-6 measures the solver and not float32 rounding (1e-5 there)."""
    with jax.enable_x64(True):
        _check_conjugate_gradient()


def _check_conjugate_gradient():
    theta, surrogate, kl = small_problem(dtype=jnp.float64)
    assert theta.dtype == jnp.float64
    damping = 0.1
    g = jax.grad(surrogate)(theta)
    fisher = np.asarray(jax.jit(jax.hessian(kl))(theta))  # dense, for reference only
    dense = np.linalg.solve(fisher + damping * np.eye(theta.size), np.asarray(g))
    fvp = fisher_vector_product(kl, theta, damping)
    x = jax.jit(lambda g: conjugate_gradient(fvp, g, theta.size, tol=1e-24))(g)
    assert theta.size == 28
    np.testing.assert_allclose(np.asarray(x), dense, rtol=0, atol=1e-6 * np.abs(dense).max())
    # the Fisher-vector product itself is the dense Fisher times the vector
    v = jax.random.normal(jax.random.PRNGKey(3), theta.shape)
    fv = fisher_vector_product(kl, theta, 0.0)(v)
    np.testing.assert_allclose(np.asarray(fv), fisher @ np.asarray(v), rtol=1e-9, atol=1e-12)


def test_accepted_step_keeps_kl_within_bound_and_improves_the_surrogate():
    theta, surrogate, kl = small_problem(1)
    max_kl = 0.01
    full = natural_step(surrogate, kl, theta, max_kl, 0.1, cg_iters=10)
    new, fraction = line_search(theta, full, surrogate, kl, max_kl, 0.8, 10)
    assert any(np.isclose(float(fraction), 0.8**k) for k in range(10))  # a backtracking step
    assert float(kl(new)) <= max_kl
    assert float(surrogate(new)) > float(surrogate(theta))


def test_a_step_that_would_break_the_kl_bound_is_shrunk():
    theta, surrogate, kl = small_problem(2)
    max_kl = 0.01
    too_far = 30 * natural_step(surrogate, kl, theta, max_kl, 0.1, cg_iters=10)
    assert float(kl(theta + too_far)) > max_kl
    new, fraction = line_search(theta, too_far, surrogate, kl, max_kl, 0.5, 10)
    assert 0 < float(fraction) < 1
    assert float(kl(new)) <= max_kl
    np.testing.assert_allclose(np.asarray(new), np.asarray(theta + fraction * too_far), rtol=1e-6)
    # no candidate accepted (a one-step search with the too-long step): the policy stays put
    new, fraction = line_search(theta, too_far, surrogate, kl, max_kl, 0.5, 1)
    assert float(fraction) == 0
    np.testing.assert_array_equal(np.asarray(new), np.asarray(theta))


def test_trainer_policy_step_respects_max_kl_and_vmaps_over_seeds():
    env = make_env("WidowxReach-Fixed-v0", {"obs": "paper"})
    cfg = TRPOConfig(
        num_envs=8,
        rollout_len=8,
        hidden=(16, 16),
        updates_per_chunk=2,
        vf_minibatches=2,
        vf_epochs=2,
    )
    trainer = TRPO(env, cfg)
    hyper = jax.tree.map(lambda x: jnp.stack([x, x]), cfg.hyper())
    keys = jnp.stack([jax.random.PRNGKey(0), jax.random.PRNGKey(1)])
    state = jax.vmap(trainer.init)(keys, hyper)
    state, metrics = jax.jit(jax.vmap(trainer.chunk))(state, hyper)
    assert metrics["kl"].shape == (2,)
    assert np.all(np.asarray(metrics["kl"]) <= cfg.max_kl * 1.0001)
    assert np.all(np.asarray(metrics["surrogate_gain"]) >= 0)
    assert np.all(np.asarray(metrics["step_fraction"]) > 0)
    assert not np.allclose(np.asarray(state.log_std[0]), np.asarray(state.log_std[1]))
