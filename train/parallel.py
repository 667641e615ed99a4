"""Data-parallel training over every device JAX sees (local GPUs, or hosts joined by
``jax.distributed``): the env batch and replay buffer are sharded along the env axis over a
one-axis mesh; parameters stay replicated, and XLA inserts the gradient all-reduce itself
because losses are means over the sharded batch. With one device nothing changes.

With several processes (``mjx-reach train --distributed``, one process per host) every process
runs the same program on its share of the envs; the primary process (index 0) writes the run
directory's files, the others only their shards of the Orbax checkpoints (see docs/scaling.md).
"""

from __future__ import annotations

import os

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mjx_reach.errors import ConfigError

AXIS = "envs"
SHARDED_FIELDS = ("env_state", "buffer")
"""Training-state fields whose leaves carry the env axis (after the seed axis)."""


ENV_VARS = ("JAX_COORDINATOR_ADDRESS", "JAX_NUM_PROCESSES", "JAX_PROCESS_ID")
"""The settings of a multi-process run: the coordinator's ``host:port`` (process 0's machine),
the process count and this process's index. JAX reads the first itself; mjx-reach reads the
others. Unset, JAX takes all three from a SLURM or Open MPI job."""


def initialize_distributed(environ=os.environ) -> None:
    """Join a multi-process run (``train --distributed``) with the settings of ``ENV_VARS``,
    or those JAX detects in a SLURM / Open MPI job when they are unset.

    CPU processes exchange gradients through gloo (TCP), GPU processes through NCCL.
    """
    count, index = (_int_var(environ, name) for name in ENV_VARS[1:])
    if (count is None) != (index is None):
        raise ConfigError(
            "set both JAX_NUM_PROCESSES and JAX_PROCESS_ID (or neither, in a SLURM or Open MPI job)"
        )
    if count is not None:
        if count < 1 or not 0 <= index < count:
            raise ConfigError(
                f"JAX_PROCESS_ID={index} must be in 0..JAX_NUM_PROCESSES-1 "
                f"(JAX_NUM_PROCESSES={count})"
            )
        address = environ.get(ENV_VARS[0], "")
        if ":" not in address:
            raise ConfigError(
                f"JAX_COORDINATOR_ADDRESS={address!r}: set it to HOST:PORT of "
                "process 0 (the same on every process), e.g. node0:12345"
            )
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(environ.get(ENV_VARS[0]), count, index)


def _int_var(environ, name: str) -> int | None:
    value = environ.get(name)
    if value is None or value == "":
        return None
    try:
        return int(value)
    except ValueError:
        raise ConfigError(f"{name}={value!r} is not a whole number") from None


def is_primary() -> bool:
    """Whether this process writes the run's files (always true in a single-process run)."""
    return jax.process_index() == 0


def sync(name: str) -> None:
    """Wait until every process reaches the point ``name`` (nothing to wait for alone)."""
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices(name)


def agree(flag: bool) -> bool:
    """The primary process's ``flag`` on every process, for decisions each would take
    differently (wall-clock ones); every process must call it. Alone, ``flag`` itself."""
    if jax.process_count() == 1:
        return bool(flag)
    from jax.experimental import multihost_utils

    return bool(multihost_utils.broadcast_one_to_all(np.asarray(flag)))


def gather(tree):
    """``tree`` with every leaf's full value on this process (NumPy), for work done by one
    process; every process must call it. Alone, ``tree`` itself."""
    if jax.process_count() == 1:
        return tree
    from jax.experimental import multihost_utils

    return multihost_utils.process_allgather(tree, tiled=True)


class Discard:
    """What a process other than the primary gets instead of a file writer (the curve
    logger): every method call does nothing."""

    def __getattr__(self, name: str):
        return lambda *args, **kwargs: None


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
        raise ConfigError(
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


def place(state, shardings):
    """``state`` laid out as ``shardings``. With several processes each gives its full copy
    from the host: a restored checkpoint's arrays are committed to this process's device, and
    ``jax.device_put`` cannot move those to other hosts' devices."""
    if jax.process_count() > 1:
        state = jax.device_get(state)
    return jax.device_put(state, shardings)


def replicated(mesh: Mesh) -> NamedSharding:
    return NamedSharding(mesh, PartitionSpec())
