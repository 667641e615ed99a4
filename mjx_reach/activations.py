"""The jnp side of the one activation table (``hardware.policy.ACTIVATIONS`` and ``SQUASHES``):
each name's ``jax.nn`` function, for training's networks and the JAX forward pass of policy
files alike, so the robot's NumPy forward pass and every JAX one read the same names."""

from __future__ import annotations

from collections.abc import Callable

import jax

from hardware import policy


def jax_activation(name: str) -> Callable[[jax.Array], jax.Array]:
    """The ``jax.nn`` function of activation ``name`` (one error for an unknown name)."""
    return getattr(jax.nn, policy.activation(name).jax_name)


def jax_squash(name: str) -> Callable[[jax.Array], jax.Array]:
    """The ``jax.nn`` function of squash ``name`` (one error for an unknown name)."""
    return getattr(jax.nn, policy.squash(name).jax_name)
