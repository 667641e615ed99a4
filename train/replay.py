"""A device-resident functional replay buffer that keeps episode boundaries (for HER).

The buffer is a ring of ``rows`` time steps × ``num_envs`` parallel envs: one ``insert`` writes
the transitions of every env for one step. Each slot is addressed by its absolute time ``tau``
(the number of rows inserted before it) and its env column, so episode arithmetic is plain
integer arithmetic along a column: a slot stores where its episode started, and ``done`` marks
where episodes ended. Everything is a pytree of arrays, so it lives in the jitted training state
and is vmapped over seeds with the rest of it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class Replay:
    """Ring buffer state. ``data`` leaves are (rows, num_envs, ...); ``count`` rows inserted."""

    data: dict
    done: jax.Array  # (rows, num_envs) 1 where an episode ended at this transition
    ep_start: jax.Array  # (rows, num_envs) absolute time of the slot's episode's first step
    cur_start: jax.Array  # (num_envs,) absolute time the running episode of each env started
    count: jax.Array  # rows inserted so far (absolute time of the next row)

    @property
    def rows(self) -> int:
        return self.done.shape[0]

    @property
    def num_envs(self) -> int:
        return self.done.shape[1]

    @property
    def size(self) -> jax.Array:
        """Rows that hold data: ``min(count, rows)``."""
        return jnp.minimum(self.count, self.rows)

    @property
    def oldest(self) -> jax.Array:
        """Absolute time of the oldest row still held."""
        return self.count - self.size


def init(example: dict, rows: int) -> Replay:
    """An empty buffer for transitions shaped like ``example`` (leaves (num_envs, ...))."""
    data = jax.tree.map(lambda x: jnp.zeros((rows,) + x.shape, x.dtype), example)
    num_envs = jax.tree.leaves(example)[0].shape[0]
    return Replay(
        data,
        jnp.zeros((rows, num_envs)),
        jnp.zeros((rows, num_envs), jnp.int32),
        jnp.zeros((num_envs,), jnp.int32),
        jnp.int32(0),
    )


def insert(buf: Replay, transition: dict, done: jax.Array) -> Replay:
    """Write one step of every env (leaves (num_envs, ...)); ``done`` ends their episodes."""
    row = buf.count % buf.rows
    data = jax.tree.map(lambda b, x: b.at[row].set(x), buf.data, transition)
    done = done.astype(buf.done.dtype)
    next_start = jnp.where(done > 0, buf.count + 1, buf.cur_start)
    return buf.replace(
        data=data,
        done=buf.done.at[row].set(done),
        ep_start=buf.ep_start.at[row].set(buf.cur_start),
        cur_start=next_start,
        count=buf.count + 1,
    )


def sample_index(buf: Replay, key: jax.Array, batch: int) -> tuple[jax.Array, jax.Array]:
    """Uniform (absolute time, env) pairs over the filled slots only."""
    k_t, k_n = jax.random.split(key)
    tau = buf.oldest + jax.random.randint(k_t, (batch,), 0, jnp.maximum(buf.size, 1))
    env = jax.random.randint(k_n, (batch,), 0, buf.num_envs)
    return tau, env


def gather(buf: Replay, tau: jax.Array, env: jax.Array) -> dict:
    """The stored transitions at absolute times ``tau`` of envs ``env``."""
    row = tau % buf.rows
    return jax.tree.map(lambda x: x[row, env], buf.data)


def sample(buf: Replay, key: jax.Array, batch: int) -> dict:
    """A uniform batch of stored transitions."""
    return gather(buf, *sample_index(buf, key, batch))


def episode_bounds(buf: Replay, tau: jax.Array, env: jax.Array, max_len: int):
    """First and last absolute time of the episode each sampled slot belongs to, as held now.

    The start is clamped to the oldest row still held (the ring may have overwritten it); the end
    is the first ``done`` at or after ``tau`` within ``max_len`` steps (the episode limit), or the
    newest row when the episode is still running.
    """
    start = jnp.maximum(buf.ep_start[tau % buf.rows, env], buf.oldest)
    ahead = tau[:, None] + jnp.arange(max_len)[None, :]
    held = ahead < buf.count
    ended = (buf.done[ahead % buf.rows, env[:, None]] > 0) & held
    last_held = jnp.minimum(tau + max_len - 1, buf.count - 1)
    end = jnp.where(ended.any(-1), tau + jnp.argmax(ended, axis=-1), last_held)
    return start, end
