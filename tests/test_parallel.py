"""Data-parallel training: 1 and 4 (forced host) devices give the same learning curve."""

from __future__ import annotations

import csv
import os
import subprocess
import sys

import pytest

SCRIPT = """
import sys, jax
from train.config import RunConfig
from train.ppo import PPOConfig
from train.runner import train
assert len(jax.devices()) == int(sys.argv[2]), jax.devices()
run = RunConfig(algo="ppo", env="WidowxReach-Random-v0", obs="goal", total_steps=3 * 512,
                run="p", runs_dir=sys.argv[1], eval_episodes=8, seeds=2)
cfg = PPOConfig(num_envs=16, rollout_len=16, minibatches=2, epochs=2, updates_per_chunk=2,
                hidden=(16, 16))
train(run, cfg, quiet=True)
"""


def run_on(devices: int, runs_dir) -> list[dict]:
    env = {
        **os.environ,
        "XLA_FLAGS": f"--xla_force_host_platform_device_count={devices}",
        "JAX_PLATFORMS": "cpu",
    }
    subprocess.run(
        [sys.executable, "-c", SCRIPT, str(runs_dir), str(devices)],
        env=env,
        check=True,
        timeout=600,
    )
    with open(runs_dir / "p" / "seed_1" / "curve.csv", newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


@pytest.mark.slow
def test_four_devices_match_one(tmp_path):
    one = run_on(1, tmp_path / "one")
    four = run_on(4, tmp_path / "four")
    assert len(one) == len(four) == 3
    for a, b in zip(one, four, strict=True):
        for key in ("policy_loss", "value_loss", "approx_kl", "entropy"):
            assert a[key] == pytest.approx(b[key], rel=1e-3, abs=1e-6), key


def test_sharding_splits_only_env_axes():
    import jax
    import jax.numpy as jnp
    import numpy as np
    from flax import struct
    from jax.sharding import Mesh

    from train.parallel import AXIS, state_shardings

    @struct.dataclass
    class S:
        params: jax.Array
        env_state: dict

    mesh = Mesh(np.array(jax.devices()[:1]), (AXIS,))
    state = S(jnp.zeros((2, 8, 8)), {"obs": jnp.zeros((2, 8, 3)), "goal": jnp.zeros((2, 8))})
    shardings = state_shardings(state, 8, mesh)
    assert shardings.params.spec == jax.sharding.PartitionSpec(None, None, None)
    assert shardings.env_state["obs"].spec == jax.sharding.PartitionSpec(None, AXIS, None)
    with pytest.raises(ValueError, match="must divide"):
        state_shardings(state, 8, Mesh(np.array(jax.devices()[:1] * 3), (AXIS,)))
