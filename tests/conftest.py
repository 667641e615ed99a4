"""Shared test set-up: a persistent JAX compilation cache and env factories that jit once."""

from __future__ import annotations

import os
from pathlib import Path

import jax
import pytest

import train  # noqa: F401  (its import turns off CPU async dispatch: see its docstring)

jax.config.update(
    "jax_compilation_cache_dir",
    os.environ.get("JAX_COMPILATION_CACHE_DIR", str(Path(__file__).parents[1] / ".jax_cache")),
)
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
if jax.default_backend() != "cpu":  # TF32 matmuls would exceed the float32 bounds of numerics.py
    jax.config.update("jax_default_matmul_precision", "float32")


@pytest.fixture(scope="session")
def batched_env():
    """``batched_env(name, **options) -> (env, jit(vmap(reset)), jit(vmap(step)))``, cached so
    every test module that asks for the same env reuses one compiled program."""
    import mjx_reach

    cache = {}

    def get(name: str, **options):
        key = (name, tuple(sorted(options.items())))
        if key not in cache:
            env = mjx_reach.make(name, **options)
            cache[key] = (env, jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step)))
        return cache[key]

    return get
