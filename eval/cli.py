"""The ``eval``, ``report`` and ``robustness`` subcommands of ``mjx-reach`` (wired in by
``train.cli``).

This module imports nothing heavy at load time, so building the parser stays fast.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from mjx_reach.errors import ConfigError

EVAL_SEED_HELP = "seed of the episodes' goals (default: eval.rollout.EVAL_SEED, as training's)"


def _eval_seed(args) -> int:
    from eval.rollout import EVAL_SEED

    return EVAL_SEED if args.eval_seed is None else args.eval_seed


def _run_dirs(args) -> list[Path]:
    """The run directories named by ``--runs "A B"`` under ``--runs-dir``."""
    names = args.runs.split()
    if not names:
        raise ConfigError('--runs needs at least one run name, e.g. --runs "ppo_env1 ppo_env2"')
    return [args.runs_dir / n for n in names]


def _print_table(csv_path: Path, md_path: Path) -> None:
    print(md_path.read_text(), end="")
    print(f"wrote {csv_path} and {md_path}")


def add_eval_parser(sub) -> None:
    p = sub.add_parser("eval", help="evaluate a run's policy files (deterministic episodes)")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--run", help="run name (directory under --runs-dir)")
    what.add_argument("--policy", type=Path, help="one exported policy file instead of a run")
    p.add_argument("--runs-dir", type=Path, default=Path("runs"), help="where runs are")
    p.add_argument("--backend", default="mjx", help="mjx | mujoco | pybullet")
    p.add_argument("--episodes", type=int, default=100, help="episodes per seed")
    p.add_argument("--env", default=None, help="refuse policies trained for another env")
    p.add_argument("--eval-seed", type=int, default=None, help=EVAL_SEED_HELP)


def add_report_parser(sub) -> None:
    p = sub.add_parser("report", help="the study's tables, learning curves and transfer table")
    p.add_argument("--runs", required=True, help='run names, space separated: "A B C"')
    p.add_argument("--runs-dir", type=Path, default=Path("runs"), help="where runs are")
    p.add_argument("--out", type=Path, default=Path("runs/report"), help="output directory")
    p.add_argument("--episodes", type=int, default=100, help="episodes per seed")
    p.add_argument("--no-transfer", action="store_true", help="skip the PyBullet transfer table")
    p.add_argument("--eval-seed", type=int, default=None, help=EVAL_SEED_HELP)
    p.add_argument("--robot-logs", default="", help="mjx-reach-robot run --log dirs: Env3/Env4")


def add_robustness_parser(sub) -> None:
    p = sub.add_parser("robustness", help="runs on nominal/randomised MJX, PyBullet, emulator")
    p.add_argument("--runs", required=True, help='run names, space separated: "A B"')
    p.add_argument("--runs-dir", type=Path, default=Path("runs"), help="where runs are")
    p.add_argument("--out", type=Path, default=Path("runs/report"), help="output directory")
    p.add_argument("--episodes", type=int, default=100, help="simulator episodes per seed")
    p.add_argument("--emulator-episodes", type=int, default=5, help="emulator episodes per seed")
    p.add_argument("--latency", type=int, default=1, help="emulator action delay (steps)")
    p.add_argument("--eval-seed", type=int, default=None, help=EVAL_SEED_HELP)


def cmd_eval(args) -> int:
    from eval.evaluate import evaluate_run, load_run, policy_run
    from eval.report import write_eval
    from train.rundir import run_path, writer

    run_dir = None if args.run is None else run_path(args.runs_dir, args.run)
    # an evaluation of a run writes into it: as its one writer (train.rundir)
    lock = writer(run_dir) if run_dir and run_dir.is_dir() else contextlib.nullcontext()
    with lock:
        if run_dir is not None:
            run, out = load_run(run_dir, env=args.env), run_dir / "eval"
        else:
            run, out = policy_run(args.policy, env=args.env), args.policy.parent / "eval"
        result = evaluate_run(run, args.backend, episodes=args.episodes, eval_seed=_eval_seed(args))
        _print_table(*write_eval(result, out))
    return 0


def cmd_report(args) -> int:
    from eval.report import make_report

    paths = make_report(
        _run_dirs(args),
        args.out,
        episodes=args.episodes,
        transfer=not args.no_transfer,
        eval_seed=_eval_seed(args),
    )
    if args.robot_logs.split():  # Tables 3/4 (eval.robot) after Tables 1/2
        from eval.robot import append_robot_tables

        append_robot_tables(args.out / "results.md", args.robot_logs.split())
    print(f"wrote {len(paths)} files to {args.out}: {', '.join(p.name for p in paths)}")
    return 0


def cmd_robustness(args) -> int:
    from eval.robustness import robustness, write_robustness

    rows = robustness(
        _run_dirs(args), args.episodes, args.emulator_episodes, args.latency, _eval_seed(args)
    )
    _print_table(*write_robustness(rows, args.out, args.latency))
    return 0
