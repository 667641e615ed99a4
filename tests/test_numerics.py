"""The float32 error bound of tests/numerics.py: its one assumption measured on this host, its
power to catch a wrong forward pass, and the parity tests re-run under other reduction orders."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numerics import ELEMENTARY_ULPS, U32, assert_forward_parity, forward_error_bound
from policies import write_policy

from hardware.policy import load_policy

ROOT = Path(__file__).parents[1]


def _grid() -> np.ndarray:
    """float32 points over the range trained networks see, dense near zero and at the tails."""
    wide = np.linspace(-30.0, 30.0, 400_001)
    small = np.geomspace(1e-30, 30.0, 50_001)
    return np.concatenate([wide, small, -small]).astype(np.float32)


REFERENCE = {
    "tanh": np.tanh,
    "elu": lambda x: np.where(x > 0, x, np.expm1(np.minimum(x, 0.0))),
    "silu": lambda x: x / (1.0 + np.exp(-x)),
    "rsqrt": lambda x: 1.0 / np.sqrt(np.abs(x) + 1e-8),
}
JAX = {
    "tanh": jnp.tanh,
    "elu": jax.nn.elu,
    "silu": jax.nn.silu,
    "rsqrt": lambda x: 1.0 / jnp.sqrt(jnp.abs(x) + 1e-8),
}


def _ulps(computed, x: np.ndarray, name: str) -> float:
    """Largest error of ``computed`` (float32 values at ``x``) relative to the float64 value."""
    exact = REFERENCE[name](x.astype(np.float64))
    error = np.abs(np.asarray(computed, dtype=np.float64) - exact)
    tiny = np.abs(exact) < 1e-30  # the absolute floor of numerics.ABS_FLOOR covers these
    return float((error[~tiny] / np.abs(exact[~tiny])).max() / U32)


@pytest.mark.parametrize("name", sorted(JAX))
def test_elementary_functions_meet_the_assumed_accuracy(name):
    """The bound assumes float32 tanh, elu, silu and the normalization scale are within
    ``ELEMENTARY_ULPS`` units of ``u`` of the exact value: XLA's (eager and jitted) and
    torch's, as SB3 runs them, on this CPU."""
    x = _grid()
    worst = {
        "jax eager": _ulps(JAX[name](x), x, name),
        "jax jit": _ulps(jax.jit(JAX[name])(x), x, name),
    }
    try:
        import torch
    except ImportError:  # the lean install: no SB3 network to measure
        torch = None
    if torch is not None and name != "rsqrt":
        fn = {"tanh": torch.tanh, "elu": torch.nn.functional.elu, "silu": torch.nn.functional.silu}
        worst["torch"] = _ulps(fn[name](torch.from_numpy(x)).numpy(), x, name)
    assert max(worst.values()) <= ELEMENTARY_ULPS, worst


def _policy(tmp_path, activation="tanh", squash="tanh"):
    rng = np.random.default_rng(3)
    layers = [
        (rng.normal(size=(9, 64)) / 3, rng.normal(size=64) * 0.1),
        (rng.normal(size=(64, 64)) / 8, rng.normal(size=64) * 0.1),
        (rng.normal(size=(64, 6)) / 8, rng.normal(size=6) * 0.1),
    ]
    mean, var = rng.normal(size=9) * 0.1, rng.uniform(0.01, 0.5, 9)
    path = write_policy(
        tmp_path / f"{activation}.npz",
        layers,
        obs="paper",
        activation=activation,
        squash=squash,
        normalize=True,
        obs_mean=mean,
        obs_var=var,
    )
    return load_policy(path)


def test_bound_is_tight_enough_to_catch_a_wrong_forward_pass(tmp_path):
    """With trained-size weights the bound stays under 1e-3 (here about 3e-4 against an
    observed 4e-7: the worst case lines every rounding up); a forward pass with the wrong
    activation, swapped observation values or one weight off by 0.01 exceeds it."""
    from mjx_reach.episodes import jax_policy

    policy = _policy(tmp_path)
    obs = np.random.default_rng(0).uniform(-1.0, 1.0, size=(500, 9))
    bound = forward_error_bound(policy, obs)
    assert bound.max() < 1e-3
    expected = policy.act(obs)
    params, act = jax_policy(policy)
    assert_forward_parity(act(params, jnp.asarray(obs, jnp.float32)), expected, bound)

    wrong_activation = jax_policy(_policy(tmp_path, activation="silu"))
    swapped = obs[:, [1, 0, *range(2, 9)]]
    nudged = jax.tree.map(lambda v: v, params)
    kernel, bias = nudged["layers"][1]
    nudged["layers"][1] = (kernel.at[3, 5].add(1e-2), bias)
    for actual in (
        wrong_activation[1](wrong_activation[0], jnp.asarray(obs, jnp.float32)),
        act(params, jnp.asarray(swapped, jnp.float32)),
        act(nudged, jnp.asarray(obs, jnp.float32)),
    ):
        with pytest.raises(AssertionError, match="more than the float32 error bound"):
            assert_forward_parity(actual, expected, bound)


REDUCTION_ORDERS = {
    "one thread": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1",
    "XNNPACK kernels": "--xla_cpu_use_xnnpack=true",
    "no fusion emitters": "--xla_cpu_use_fusion_emitters=false",
}
"""XLA CPU settings that change how matmuls and fused elementwise ops are computed (thread
splits, kernel library, loop emitters), as another CPU model or jaxlib build would."""


@pytest.mark.slow
@pytest.mark.parametrize("setting", sorted(REDUCTION_ORDERS))
def test_parity_holds_under_other_reduction_orders(setting):
    """The jnp-vs-NumPy parity test passes in a fresh process under each XLA setting."""
    env = {**os.environ, "XLA_FLAGS": REDUCTION_ORDERS[setting], "PYTHONPATH": str(ROOT)}
    argv = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"]
    argv += ["tests/test_eval.py::test_jax_forward_matches_numpy_policy"]
    done = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert "4 passed" in done.stdout  # one per layout kind: paper, goal, dict, dict_base
