"""Optuna trial batching: K JAX PPO trials one after another vs K trials in one program.

Each mode runs ``mjx-reach tune`` end to end in a fresh process (no persistent compilation
cache), on a small config, and prints a Markdown row for docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SMALL = ["num_envs=16", "rollout_len=16", "updates_per_chunk=4", "minibatches=2", "epochs=2"]


def session(trials: int, batch: int, steps: int, episodes: int) -> float:
    """Wall seconds of one tuning session of ``trials`` trials, ``batch`` per program."""
    with tempfile.TemporaryDirectory() as tmp:
        space = Path(tmp) / "space.yaml"
        space.write_text("learning_rate: {low: 1.0e-4, high: 1.0e-2, log: true}\n")
        cmd = [
            sys.executable,
            "-m",
            "train.cli",
            "tune",
            "--algo",
            "ppo",
            "--trials",
            str(trials),
            "--batch",
            str(batch),
            "--steps",
            str(steps),
            "--search",
            str(space),
            "--eval-episodes",
            str(episodes),
            "--storage",
            f"sqlite:///{tmp}/s.db",
            "--out",
            f"{tmp}/best.yaml",
        ]
        for item in SMALL:
            cmd += ["--set", item]
        env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
        t0 = time.perf_counter()
        subprocess.run(
            cmd, check=True, env=env, cwd=tmp, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=4)
    parser.add_argument("--steps", type=int, default=4096)
    parser.add_argument("--episodes", type=int, default=20)
    args = parser.parse_args()
    seq = session(args.trials, 1, args.steps, args.episodes)
    bat = session(args.trials, args.trials, args.steps, args.episodes)
    print("| trials | steps/trial | sequential (batch 1) s | batched (one program) s | speed-up |")
    print("|---|---|---|---|---|")
    print(f"| {args.trials} | {args.steps} | {seq:.1f} | {bat:.1f} | {seq / bat:.2f}x |")


if __name__ == "__main__":
    main()
