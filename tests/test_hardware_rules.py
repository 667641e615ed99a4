"""``hardware.rules`` gives the same numbers under NumPy (robot PC) and JAX (the jitted env)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from hardware import rules, widowx
from hardware.config import RobotConfig
from hardware.ticks import TickMap
from mjx_reach import task

BOUNDS = np.asarray(widowx.ACTION_BOUNDS)
LOW, HIGH = np.asarray(widowx.TARGET_LOW), np.asarray(widowx.TARGET_HIGH)
WS_LOW, WS_HIGH = np.asarray(widowx.WORKSPACE_LOW), np.asarray(widowx.WORKSPACE_HIGH)


def test_next_targets_numpy_and_jax_agree():
    rng = np.random.default_rng(0)
    targets = rng.uniform(LOW - 0.1, HIGH + 0.1, (2000, 6))
    actions = rng.uniform(-3, 3, (2000, 6))
    for scale in (1.0, 0.5):
        np_out = rules.next_targets(targets, actions, BOUNDS, LOW, HIGH, scale, np)
        jax_fn = jax.jit(lambda t, a, s=scale: rules.next_targets(t, a, BOUNDS, LOW, HIGH, s, jnp))
        jax_out = np.asarray(jax_fn(jnp.asarray(targets, jnp.float32), jnp.asarray(actions)))
        np.testing.assert_allclose(jax_out, np_out, atol=1e-6)
        assert np.all(np.abs(np_out - np.clip(targets, LOW, HIGH)) <= BOUNDS * scale + 1e-12)
        np.testing.assert_allclose(
            task.next_targets(targets, actions, np, scale), np_out, atol=1e-6
        )  # the env's rule is this rule


def test_in_box_numpy_and_jax_agree():
    rng = np.random.default_rng(1)
    points = rng.uniform(WS_LOW - 0.05, WS_HIGH + 0.05, (5000, 3))
    expected = rules.in_box(points, WS_LOW, WS_HIGH, np)
    got = np.asarray(jax.jit(lambda p: rules.in_box(p, WS_LOW, WS_HIGH, jnp))(points))
    np.testing.assert_array_equal(got, expected)
    assert 0.2 < expected.mean() < 0.9  # both sides of the faces were drawn
    np.testing.assert_array_equal(task.in_workspace(points, np), expected)


def test_tick_grid_is_the_envs_and_the_drivers():
    base, size = rules.tick_grid()
    np.testing.assert_allclose(task.TICK_BASE, base, rtol=1e-6)
    np.testing.assert_allclose(task.TICK_SIZE, size, rtol=1e-6)
    tm = TickMap(RobotConfig())
    np.testing.assert_allclose(tm.resolution, size, rtol=1e-12)
    rng = np.random.default_rng(2)
    q = rng.uniform(LOW + 0.01, HIGH - 0.01, (3000, 6))
    np_q = rules.quantize(q, base, size, np)
    np.testing.assert_allclose(tm.quantize(q), np_q, atol=1e-9)  # what the servos are sent
    # the env runs in float32: the same float32 inputs give the same grid points
    q32, base32, size32 = (np.asarray(x, np.float32) for x in (q, base, size))
    jax_q = np.asarray(jax.jit(lambda x: rules.quantize(x, base32, size32, jnp))(q32))
    np.testing.assert_allclose(jax_q, rules.quantize(q32, base32, size32, np), atol=1e-6)
    assert np.all(np.abs(np_q - q) <= size / 2 + 1e-12)
