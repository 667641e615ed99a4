"""Data-parallel training over every device JAX sees (local GPUs, or hosts joined by
``jax.distributed``): the env batch and replay buffer are sharded along the env axis over a
one-axis mesh; parameters stay replicated, and XLA inserts the gradient all-reduce itself
because losses are means over the sharded batch. With one device nothing changes.
"""

from __future__ import annotations

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "envs"
SHARDED_FIELDS = ("env_state", "buffer")
"""Training-state fields whose leaves carry the env axis (after the seed axis)."""


def initialize_distributed() -> None:
    """Join a multi-host run (cluster settings from the environment, as JAX documents)."""
    jax.distributed.initialize()


def device_mesh() -> Mesh | None:
    """A mesh over all devices, or None on a single device (the default, unchanged path)."""
    devices = jax.devices()
    return Mesh(np.array(devices), (AXIS,)) if len(devices) > 1 else None


def state_shardings(state, num_envs: int, mesh: Mesh):
    """Shardings for a seed-batched training state: env-axis leaves split, the rest replicated.

    A leaf under ``SHARDED_FIELDS`` is split along its first axis after the seed axis whose
    size is ``num_envs``; ``num_envs`` must divide by the device count.
    """
    if num_envs % mesh.size:
        raise ValueError(
            f"num_envs={num_envs} must divide by the {mesh.size} devices: pick a multiple"
        )

    def spec(path, leaf):
        axes = [None] * np.ndim(leaf)
        if any(getattr(k, "name", None) in SHARDED_FIELDS for k in path):
            for axis in range(1, np.ndim(leaf)):
                if leaf.shape[axis] == num_envs:
                    axes[axis] = AXIS
                    break
        return NamedSharding(mesh, PartitionSpec(*axes))

    return jax.tree_util.tree_map_with_path(spec, state)


def replicated(mesh: Mesh) -> NamedSharding:
    return NamedSharding(mesh, PartitionSpec())
