"""The platform profile: which scale of bundled settings a run gets.

The bundled hyperparameters (``train/hparams/<algo>.yaml``) are sized for a GPU (thousands of
parallel envs, large batches). On a machine without an accelerator they would run for hours, so
on the CPU platform ``CPU_PROFILE`` applies on top of them: fewer envs, smaller networks, a step
budget that learns in minutes. It is the one home of the CPU sizes: ``train.config.resolve``
(training, tuning), the learning tests and the CPU benchmarks read it from here. ``auto`` (the
default) picks ``cpu`` when JAX finds no GPU or TPU; ``--platform cpu|gpu`` forces either; the
chosen one is recorded in the run's ``config.yaml``.
"""

from __future__ import annotations

import os

from eval.study import ENV1, ENV2

PLATFORMS = ("auto", "cpu", "gpu")


def usable_cores() -> int:
    """The cores this process may run on (its affinity mask, so ``taskset -c 0`` gives 1), not
    the machine's count: parallel seed processes beyond it share a core and each seed's own
    wall time grows with their number."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS has no affinity mask
        return os.cpu_count() or 1


OFF_POLICY_CPU = dict(
    num_envs=16,
    collect_steps=1,
    grad_steps=4,
    iterations_per_chunk=250,
    batch_size=256,
    buffer_size=50_000,
    learning_starts=1000,
    hidden=(64, 64),
)
"""The off-policy agents' CPU sizes: 16 envs, 4 gradient steps of batch 256 per env-step batch,
64x64 networks, 4,000 env steps a chunk."""

# Env2 at the CPU profile: fewer gradient steps per env step, more env steps. At 16 envs more
# updates per env step learn less: CPU runs of seeds 0-2 in one program, 1,000 episodes a seed
# (docs/bench/offpolicy_cpu_updates/): TD3 at 500k SR@5 mean 0.646 with 8 gradient steps per
# batched env step, 0.859 with 4 (Env1's), 0.852 with 2, 0.918 with 2 at 2M; SAC at 300k 0.677
# with 4, 0.831 with 2, and 0.881 with 1 at 600k; at 500k steps a 10x buffer or a 3x smaller
# learning rate are within the spread (at 2M the 10x buffer wins: TD3's and DDPG's entries).
# The 10-seed mjx cells, 1,000 episodes a seed, against the previous profile's
# (docs/bench/mjx_env2_cpu_profile/): SAC 0.684 / min 0.574 -> 0.861 / 0.805, and at 128x128
# (seeds 0-2: 0.881 -> 0.918) 0.909 / 0.894; TD3 0.822 / 0.757 -> 0.886 / 0.805 (and 0.894 /
# 0.833 at 128x128 for 2.4x the time: kept at 64x64), TD3+HER 0.765 / 0.686 -> 0.819 / 0.695
# (its entry says what 128x128 gave); DDPG 0.859 / 0.831 (no cell before; 2M steps 0.851 /
# 0.768, exploration noise 0.1 0.808 / 0.762). TD3's two critic steps per actor step
# (policy_delay 2) need an even count.
CPU_PROFILE: dict[str, dict[str, dict]] = {
    "sac": {
        "default": OFF_POLICY_CPU,
        ENV1: {"total_steps": 60_000},
        ENV2: {"grad_steps": 1, "total_steps": 1_000_000, "hidden": (128, 128)},
    },
    "td3": {
        "default": OFF_POLICY_CPU,
        ENV1: {"total_steps": 60_000},
        # a 10x buffer (500k, was 50k: the last 2.5 % of a 2M run): the 10-seed cell 0.886 /
        # min 0.805 -> 0.933 / 0.909, every seed up; single seeds on another host's cores
        # (bench/lists/td3_ddpg_cpu_screen*.txt): 1M alike, 32 envs and 4M steps with 1M 0.95
        ENV2: {"grad_steps": 2, "total_steps": 2_000_000, "buffer_size": 500_000},
    },
    "ddpg": {
        "default": OFF_POLICY_CPU,
        ENV1: {"total_steps": 60_000},
        # 128x128: SR@50 0.88 -> 0.90 / 0.91 (seeds 0 / 1), SR@5 0.08 -> 0.38; 32 envs, 2M steps
        # (the same gradient steps on twice the data) and a 500k buffer (was 16, 1M, 50k): the
        # 10-seed cell 0.859 / min 0.831 -> 0.931 / 0.875, every seed up (single seeds: 32 envs
        # alone 0.91-0.92, the buffer alone 0.83-0.92; bench/lists/td3_ddpg_cpu_screen*.txt)
        ENV2: {
            "grad_steps": 1,
            "total_steps": 2_000_000,
            "hidden": (128, 128),
            "num_envs": 32,
            "buffer_size": 500_000,
        },
    },
    "sac_her": {
        "default": OFF_POLICY_CPU,
        ENV1: {"total_steps": 60_000},
        # 1 gradient step at 1M against 4 at 300k, seeds 0-2: SR@5 0.659 against 0.619, each
        # seed -0.12 to +0.25 (within the spread; the 10-seed cell at 1: 0.602); at 1 and 1M,
        # 64x64 -> 128x128, the 10-seed cell: 0.602 / min 0.448 -> 0.773 / 0.668, every seed up;
        # on dict_base (sac_her.yaml) 0.878 / 0.764, every seed up again, its misses just
        # outside the sparse reward's 5 mm (SR@10 0.93-0.96); the reward within 3 mm instead:
        # 0.916 / 0.897, SR@2 0.477 -> 0.763 (docs/bench/mjx_env2_cpu_profile/)
        ENV2: {
            "grad_steps": 1,
            "total_steps": 1_000_000,
            "hidden": (128, 128),
            "sparse_threshold": 0.003,
        },
    },
    "td3_her": {
        "default": OFF_POLICY_CPU,
        ENV1: {"total_steps": 60_000},
        # 300k -> 900k at 4 gradient steps: SR@5 0.637 / 0.768 / 0.641 -> 0.814 / 0.893 / 0.806
        # (seeds 0-2, 1,000 episodes; docs/bench/td3her_env2_cpu_arms/); at 2 and 1.8M, 64x64 ->
        # 128x128, the 10-seed cell: 0.819 / min 0.695 -> 0.909 / 0.871, every seed up; on
        # dict_base (td3_her.yaml) 0.934 / 0.870, nine seeds up
        ENV2: {"grad_steps": 2, "total_steps": 1_800_000, "hidden": (128, 128)},
    },
}
"""Per algorithm, the ``default`` and per-env overrides of its bundled settings on the CPU
platform; an algorithm without an entry (PPO, A2C, TRPO, ACKTR, the SB3 ones) is CPU-sized
already."""

PROFILE_SOURCE = "the CPU profile (train/platform.py)"
"""How errors and the banner name ``CPU_PROFILE``."""


def cpu_settings(algo: str, env: str) -> dict:
    """The CPU profile's overrides of ``algo``'s bundled settings on ``env`` (empty if none)."""
    entry = CPU_PROFILE.get(algo, {})
    return {**entry.get("default", {}), **entry.get(env, {})}


def detect() -> str:
    """``gpu`` when JAX's default backend is an accelerator, else ``cpu``."""
    import jax

    return "cpu" if jax.default_backend() == "cpu" else "gpu"


def resolve(choice: str) -> str:
    """``cpu`` or ``gpu`` for a ``--platform`` value (``auto`` detects)."""
    return detect() if choice == "auto" else choice


def banner(chosen: str, requested: str, algo: str) -> str:
    """The first line a training run prints: its platform profile and how to change it."""
    how = "detected" if requested == "auto" else "forced by --platform"
    if chosen == "gpu":
        return f"platform: gpu ({how}): bundled settings at GPU scale; --platform cpu for CPU scale"
    if algo in CPU_PROFILE:
        scale = f"{algo}'s bundled settings at CPU scale ({PROFILE_SOURCE})"
    else:
        scale = f"{algo}'s bundled settings are CPU-sized already"
    return f"platform: cpu ({how}): {scale}; --platform gpu for the GPU scale"
