"""Running mean/variance of observations (batched parallel-variance merge), as a pytree."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

EPS = 1e-8
CLIP = 10.0


@struct.dataclass
class RunningStats:
    mean: jax.Array
    var: jax.Array
    count: jax.Array

    @classmethod
    def create(cls, size: int) -> RunningStats:
        return cls(jnp.zeros(size), jnp.ones(size), jnp.float32(1e-4))

    def update(self, batch: jax.Array, weight: float = 1.0) -> RunningStats:
        """Merge a batch (..., size) into the statistics (Chan et al.'s parallel algorithm),
        each row counting ``weight`` observations."""
        batch = batch.reshape(-1, batch.shape[-1])
        n = jnp.float32(batch.shape[0] * weight)
        b_mean, b_var = batch.mean(0), batch.var(0)
        total = self.count + n
        delta = b_mean - self.mean
        mean = self.mean + delta * n / total
        m2 = self.var * self.count + b_var * n + delta**2 * self.count * n / total
        return RunningStats(mean, m2 / total, total)

    def normalize(self, x: jax.Array) -> jax.Array:
        return jnp.clip((x - self.mean) / jnp.sqrt(self.var + EPS), -CLIP, CLIP)


def export_meta(enabled: bool) -> dict:
    """The policy file's ``obs_norm`` entry matching ``RunningStats.normalize``."""
    return {"enabled": enabled, "eps": EPS, "clip": CLIP}
