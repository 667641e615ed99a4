"""``mjx-reach`` command line: train (and, as they land, eval, report, tune, render, view)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from train import platform
from train.config import ConfigError, RunConfig, load_yaml, parse_set, resolve, sections
from train.tune import add_tune_parser, cmd_tune


def add_train_parser(sub) -> None:
    p = sub.add_parser("train", help="train an agent (many seeds in one run)")
    p.add_argument("--algo", default="ppo", help="algorithm (ppo, sac, td3, ...)")
    p.add_argument("--env", default="WidowxReach-Fixed-v0", help="registered env name")
    p.add_argument("--obs", default=None, help="observation layout: paper | goal | dict")
    p.add_argument("--seeds", type=int, default=None, help="number of seeds trained together")
    p.add_argument("--seed", type=int, default=None, help="first seed")
    p.add_argument("--steps", type=int, default=None, help="env steps per seed")
    p.add_argument("--num-envs", type=int, default=None, help="parallel envs per seed")
    p.add_argument("--run", default=None, help="run name (directory under runs/)")
    p.add_argument("--runs-dir", default=None, help="where run directories go (default runs/)")
    p.add_argument("--hparams", type=Path, default=None, help="hyperparameter YAML file")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override any config key (repeatable)",
    )
    p.add_argument("--resume", action="store_true", help="continue the named run")
    p.add_argument("--platform", default=None,
                   help="bundled settings scale: auto (cpu if no GPU) | cpu | gpu")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--distributed", action="store_true",
                   help="join a multi-host run via jax.distributed.initialize()")  # fmt: skip


def cmd_train(args) -> int:
    from train.algos import trainer_class
    from train.runner import default_run_name, load_config, train

    if args.distributed:
        from train.parallel import initialize_distributed

        initialize_distributed()
    if args.resume:
        if not args.run:
            raise ConfigError("--resume needs --run NAME of the run to continue")
        run_dir = Path(args.runs_dir or "runs") / args.run
        from train import sb3

        saved = (run_dir / "config.yaml").is_file() and load_yaml(run_dir / "config.yaml")
        if saved and saved.get("run", {}).get("algo") in sb3.SB3_ALGOS:
            raise ConfigError(
                f"{run_dir} is an SB3 baseline run; --resume covers the JAX trainers only: "
                "start the SB3 run again under a new --run name"
            )
        run, algo_cfg = load_config(run_dir)
        if args.steps:
            run = RunConfig(**{**run.to_dict(), "total_steps": args.steps})
        summary = train(run, algo_cfg, resume=True, quiet=args.quiet)
        return _report(summary, run_dir)

    from train import sb3

    if args.algo in sb3.SB3_ALGOS:  # SB3 baselines on the Gymnasium env: their own runner
        cls, train = sb3.trainer_class(args.algo), sb3.train
    else:
        cls = trainer_class(args.algo)
    user = load_yaml(args.hparams) if args.hparams else {}
    first = {k: v for k, v in {"algo": args.algo, "env": args.env}.items()}
    where = str(args.hparams)
    obs = args.obs or sections(user, args.env, "paper", where).get("obs") or _bundled_obs(args)
    flags = {
        "seeds": args.seeds,
        "seed": args.seed,
        "total_steps": args.steps,
        "num_envs": args.num_envs,
        "run": args.run,
        "runs_dir": args.runs_dir,
        "obs": obs,
        "platform": args.platform,
    }
    flags = {k: v for k, v in flags.items() if v is not None}
    overrides = [
        (where, sections(user, args.env, obs, where)),
        ("the command line", flags),
        ("--set", parse_set(args.set)),
    ]
    run, algo_cfg = resolve(cls.Config, RunConfig(**first), overrides, args.env, obs)
    if not run.run:
        run = RunConfig(**{**run.to_dict(), "run": default_run_name(run)})
    print(platform.banner(run.platform, args.platform or "auto"))
    summary = train(run, algo_cfg, quiet=args.quiet)
    return _report(summary, Path(run.runs_dir) / run.run)


def _bundled_obs(args) -> str:
    from train.config import HPARAMS_DIR

    path = HPARAMS_DIR / f"{args.algo}.yaml"
    data = load_yaml(path) if path.exists() else {}
    return sections(data, args.env, "paper").get("obs", "paper")


def _report(summary: dict, run_dir: Path) -> int:
    m = summary["eval_mean"]
    print(f"run directory: {run_dir}")
    print(
        f"train wall time: {summary['train_wall_s']:.1f} s for {len(summary['seeds'])} seed(s)"
        f" (compile {summary['compile_s']:.1f} s)"
    )
    print(
        "deterministic eval ({:.0f} episodes/seed): return {:.3f}  SR@50 {:.2f}  SR@20 {:.2f}  "
        "SR@10 {:.2f}  SR@5 {:.2f}".format(
            m["episodes"],
            m["return"],
            m["success_50mm"],
            m["success_20mm"],
            m["success_10mm"],
            m["success_5mm"],
        )
    )
    return 0


def add_eval_parsers(sub) -> None:
    """``eval``, ``report`` and ``robustness``: their options and commands live in ``eval.cli``."""
    from eval.cli import add_eval_parser, add_report_parser, add_robustness_parser

    add_eval_parser(sub)
    add_report_parser(sub)
    add_robustness_parser(sub)


def cmd_eval(args) -> int:
    from eval.cli import cmd_eval as run

    return run(args)


def cmd_report(args) -> int:
    from eval.cli import cmd_report as run

    return run(args)


def cmd_robustness(args) -> int:
    from eval.cli import cmd_robustness as run

    return run(args)


def add_render_parsers(sub) -> None:
    """``render`` (videos under runs/<RUN>/render/) and ``view``; both run ``mjx_reach.render``."""
    p = sub.add_parser("render", help="render deterministic policy rollouts to MP4 and GIF")
    p.add_argument("--run", help="run name (directory under --runs-dir)")
    p.add_argument("--policy", type=Path, help="one exported policy file instead of a run")
    p.add_argument("--runs-dir", type=Path, default=Path("runs"), help="where runs are")
    p.add_argument("--seed", type=int, default=0, help="render the run's seed_<k> policy")
    p.add_argument("--episodes", type=int, default=4, help="episodes to render")
    p.add_argument("--goal-seed", type=int, default=0, help="seed of the episodes' goals")
    p.add_argument("--backend", default="mujoco", help="mujoco | pybullet | mjx (JAX rollouts)")
    p.add_argument("--grid", type=int, default=0, help="also a grid video of N MJX episodes")
    p.add_argument("--replay", type=Path, help="robot --log episode CSV (+ sim twin of a policy)")
    p.add_argument("--out", type=Path, default=None, help="output directory")
    p.add_argument("--no-gif", action="store_true", help="MP4 only")
    v = sub.add_parser("view", help="watch a policy in the interactive MuJoCo viewer")
    v.add_argument("policy", type=Path, help="exported policy file")
    v.add_argument("--episodes", type=int, default=10, help="episodes to play")
    v.add_argument("--goal-seed", type=int, default=0, help="seed of the episodes' goals")


def cmd_render(args) -> int:
    from mjx_reach.render import cli

    return cli(args)


def cmd_view(args) -> int:
    from mjx_reach.render import view

    view(args.policy, args.episodes, args.goal_seed)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mjx-reach", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    add_train_parser(sub)
    add_eval_parsers(sub)
    add_render_parsers(sub)
    add_tune_parser(sub)
    return parser


COMMANDS = {
    "train": cmd_train,
    "eval": cmd_eval,
    "report": cmd_report,
    "robustness": cmd_robustness,
    "render": cmd_render,
    "view": cmd_view,
    "tune": cmd_tune,
}


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except (ConfigError, ValueError, FileNotFoundError) as exc:
        print(f"mjx-reach {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
