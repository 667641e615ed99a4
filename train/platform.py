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

# Env2 at the CPU profile: fewer gradient steps per env step and more env steps. At 4 gradient
# steps per 16 env steps (Env1's setting) the off-policy agents over-fit their 50k buffer: CPU
# runs of seeds 0-2 in one program, 1,000 episodes a seed (docs/bench/offpolicy_cpu_updates/):
# TD3 (500k) SR@5 mean 0.859 at 4, 0.852 at 2, 0.646 at 8; batch 1024 instead of 256: 0.721;
# at 2, 1M: 0.904, 2M: 0.918 (every seed 0.907-0.927). SAC (300k) 0.677 at 4, 0.831 at 2; 600k
# at 2: 0.845, at 1: 0.881. A 500k buffer or lr 3e-4 (TD3): within the seed spread. TD3's two
# critic steps per actor step (policy_delay 2) keep it at 2; DDPG and SAC+HER follow SAC.
CPU_PROFILE: dict[str, dict[str, dict]] = {
    "sac": {
        "default": OFF_POLICY_CPU,
        ENV1: {"total_steps": 60_000},
        ENV2: {"grad_steps": 1, "total_steps": 1_000_000, "hidden": (128, 128)},
    },
    "td3": {
        "default": OFF_POLICY_CPU,
        ENV1: {"total_steps": 60_000},
        ENV2: {"grad_steps": 2, "total_steps": 2_000_000},
    },
    "ddpg": {
        "default": OFF_POLICY_CPU,
        ENV1: {"total_steps": 60_000},
        # 128x128: SR@50 0.88 -> 0.90 / 0.91 (seeds 0 / 1), SR@5 0.08 -> 0.38
        ENV2: {"grad_steps": 1, "total_steps": 1_000_000, "hidden": (128, 128)},
    },
    "sac_her": {
        "default": OFF_POLICY_CPU,
        ENV1: {"total_steps": 60_000},
        ENV2: {"grad_steps": 1, "total_steps": 1_000_000},
    },
    "td3_her": {
        "default": OFF_POLICY_CPU,
        ENV1: {"total_steps": 60_000},
        # 300k -> 900k at 4 gradient steps: SR@5 0.637 / 0.768 / 0.641 -> 0.814 / 0.893 / 0.806
        # (seeds 0-2, 1,000 episodes; docs/bench/td3her_env2_cpu_arms/)
        ENV2: {"grad_steps": 2, "total_steps": 1_800_000},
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
