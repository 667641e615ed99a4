"""The study on MJX: every JAX algorithm on Env1 and Env2, 10 seeds each, then the report.

Each algorithm of ``train.algos.ALGOS`` trains on both envs in the study's observation layout and
the goal-aware one (the HER agents in the ``dict`` layout), all seeds in one batched run, with its
bundled hyperparameters (``train/hparams``). Its policy files are then evaluated (100
deterministic episodes per seed) and ``docs/results.md`` gets the Table 1/2 layout, the learning
curves (under ``docs/results/``) and the study's numbers side by side. Runs that already have a
``summary.json`` are reused unless ``--retrain``; a run that fails is listed, not fatal.

    python bench/benchmark_study.py                       # make benchmark-study (GPU)
    python bench/benchmark_study.py --tiny --runs-dir /tmp/runs --out /tmp/results.md   # CPU
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import traceback
from pathlib import Path

ENVS = {"env1": "WidowxReach-Fixed-v0", "env2": "WidowxReach-Random-v0"}
TINY = dict(num_envs=16, rollout_len=8, minibatches=2, epochs=2, updates_per_chunk=1,
            iterations_per_chunk=2, hidden=(16, 16), batch_size=32, learning_starts=32,
            buffer_size=3200)  # fmt: skip
"""Tiny settings (``--tiny``), each applied where the algorithm's config has the field."""


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--algos", nargs="+", help="algorithms (default: every one in train.algos)")
    p.add_argument("--obs", nargs="+", help="only these layouts (default: all of each algorithm)")
    p.add_argument("--seeds", type=int, default=10, help="seeds per run")
    p.add_argument("--steps", type=int, help="env steps per seed (default: the bundled hparams)")
    p.add_argument("--episodes", type=int, default=100, help="evaluation episodes per seed")
    p.add_argument("--runs-dir", type=Path, default=Path("runs/study"), help="run directories")
    p.add_argument("--out", type=Path, default=Path("docs/results.md"), help="the report")
    p.add_argument("--no-transfer", action="store_true", help="skip the PyBullet transfer table")
    p.add_argument("--retrain", action="store_true", help="train runs that already finished")
    p.add_argument("--tiny", action="store_true", help="CPU smoke test: 2 seeds, one chunk")
    p.add_argument(
        "--cpu",
        action="store_true",
        help="CPU scale: off-policy agents with train.offpolicy.CPU_SCALE",
    )
    args = p.parse_args(argv)
    if args.tiny:
        args.seeds, args.episodes = min(args.seeds, 2), min(args.episodes, 10)
    return args


def layouts(algo: str) -> tuple[str, ...]:
    """The study's layout and the goal-aware one; the HER agents read the goal dict."""
    from train.algos import trainer_class

    return ("dict",) if getattr(trainer_class(algo), "use_her", False) else ("paper", "goal")


def train_run(algo: str, env: str, obs: str, name: str, args) -> Path:
    """Train one run with the bundled hparams (and ``TINY`` with ``--tiny``); its directory."""
    from train.algos import trainer_class
    from train.config import RunConfig, resolve
    from train.runner import train

    cls = trainer_class(algo)
    flags = {"obs": obs, "seeds": args.seeds, "run": name, "runs_dir": str(args.runs_dir),
             "eval_episodes": args.episodes}  # fmt: skip
    if args.steps:
        flags["total_steps"] = args.steps
    overrides = [flags]
    names = {f.name for f in dataclasses.fields(cls.Config)}
    if args.cpu:  # PPO's bundled settings are CPU-sized already
        from train.offpolicy import CPU_SCALE, OffPolicyConfig

        if issubclass(cls.Config, OffPolicyConfig):
            overrides.append(CPU_SCALE)
    if args.tiny:
        overrides.append({**{k: v for k, v in TINY.items() if k in names}, "total_steps": 1})
    run, cfg = resolve(cls.Config, RunConfig(algo=algo, env=env), overrides, env, obs)
    train(run, cfg, quiet=True)
    return args.runs_dir / name


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.tiny or args.cpu:
        import jax

        jax.config.update("jax_platforms", "cpu")
    from eval.report import make_report
    from train.algos import ALGOS

    algos = args.algos or list(ALGOS)
    run_dirs, failed = [], []
    for algo in algos:
        for short, env in ENVS.items():
            for obs in [o for o in layouts(algo) if not args.obs or o in args.obs]:
                name = f"{algo}_{short}_{obs}"
                run_dir = args.runs_dir / name
                if (run_dir / "summary.json").is_file() and not args.retrain:
                    print(f"{name}: reusing the finished run in {run_dir}")
                    run_dirs.append(run_dir)
                    continue
                t0 = time.perf_counter()
                try:
                    run_dirs.append(train_run(algo, env, obs, name, args))
                except Exception as exc:  # keep the other runs of a long benchmark
                    traceback.print_exc()
                    failed.append(f"{name} failed: {type(exc).__name__}: {exc}")
                    continue
                print(f"{name}: trained in {time.perf_counter() - t0:.0f} s")
    if not run_dirs:
        print("no run finished; nothing to report", file=sys.stderr)
        return 1
    figures = args.out.with_suffix("")
    paths = make_report(run_dirs, figures, episodes=args.episodes, transfer=not args.no_transfer,
                        markdown=args.out, notes=failed)  # fmt: skip
    print(f"wrote {args.out} ({len(paths) - 1} more files in {figures})")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
