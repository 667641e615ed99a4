"""``mjx-reach`` command line: train, tune, eval, report, robustness, render and view."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mjx_reach.errors import io_error_line, is_bad_input
from train import platform
from train.config import (
    ConfigError,
    RunConfig,
    load_yaml,
    parse_set,
    resolve,
    sections,
)
from train.rundir import check_name, ensure_free, run_path
from train.study import add_study_parser, cmd_study
from train.tune import add_tune_parser, cmd_tune

TRAIN_EPILOG = """\
a run name is one path component (letters, digits, '.', '_', '-'); one that exists is refused
unless --resume continues it or --overwrite starts it again (--overwrite deletes only a run
made by mjx-reach). One process writes a run at a time: a second is refused, naming the first.
Ctrl-C stops after the running chunk (twice: at once), keeps the last checkpoint, exports its
policies and prints the command that resumes the run.

exit codes:
{codes}"""


def exit_codes() -> str:
    """The exit codes of every ``mjx-reach`` command, for ``--help``."""
    from train.runner import EXIT_CODES

    return "\n".join(f"  {code:<4} {what}" for code, what in EXIT_CODES.items())


def add_train_parser(sub) -> None:
    p = sub.add_parser(
        "train",
        help="train an agent (many seeds in one run)",
        epilog=TRAIN_EPILOG.format(codes=exit_codes()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--algo", default=None, help="algorithm (default ppo; see train/algos.py)")
    p.add_argument("--env", default=None, help="registered env name (default Env1, fixed goal)")
    p.add_argument(
        "--obs", default=None, help="observation layout: paper | goal | goal_base | dict"
    )
    p.add_argument("--seeds", type=int, default=None, help="number of seeds trained together")
    p.add_argument("--seed", type=int, default=None, help="first seed")
    p.add_argument(
        "--steps", type=int, default=None, help="env steps per seed (--resume: extend to this)"
    )
    p.add_argument("--num-envs", type=int, default=None, help="parallel envs per seed")
    p.add_argument("--run", default=None, help="run name (directory under runs/)")
    p.add_argument("--runs-dir", default=None, help="where run directories go (default runs/)")
    p.add_argument("--hparams", type=Path, default=None, help="hyperparameter YAML file")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override any config key (repeatable; with --resume: the resumable ones)",
    )
    p.add_argument("--resume", action="store_true", help="continue the named run where it is")
    p.add_argument("--overwrite", action="store_true", help="delete the named run, start again")
    p.add_argument(
        "--platform", default=None, help="bundled settings scale: auto (cpu if no GPU) | cpu | gpu"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--distributed",
        action="store_true",
        help="one process of a multi-host run: JAX_COORDINATOR_ADDRESS, JAX_NUM_PROCESSES, "
        "JAX_PROCESS_ID (or a SLURM / Open MPI job); see docs/scaling.md",
    )


RESUME_FLAGS = ("algo", "env", "obs", "seeds", "seed", "num_envs", "hparams", "platform")
"""Flags that describe a new run: with ``--resume`` they may only repeat the saved values."""


def cmd_train(args) -> int:
    from train import algos
    from train.parallel import is_primary
    from train.runner import default_run_name, resume_config, train

    if args.distributed:
        from train.parallel import initialize_distributed

        initialize_distributed()
    if args.run is not None:
        check_name(args.run)
    if args.resume:
        if not args.run:
            raise ConfigError("--resume needs --run NAME of the run to continue")
        if args.overwrite:
            raise ConfigError("--resume and --overwrite exclude each other: pick one")
        run_dir = run_path(args.runs_dir or "runs", args.run)
        if run_dir.is_dir() and is_primary():  # the primary alone locks a multi-process run
            ensure_free(run_dir)
        overrides = parse_set(args.set)
        if args.steps is not None:
            overrides["total_steps"] = args.steps
        run, algo_cfg, changes = resume_config(run_dir, overrides)
        _check_resume_flags(args, run, algo_cfg)
        summary = train(run, algo_cfg, resume=True, quiet=args.quiet, changes=changes)
        return _report(summary, run_dir)

    algo_name = args.algo or "ppo"
    env = args.env or "WidowxReach-Fixed-v0"
    algo = algos.get(algo_name)
    user = load_yaml(args.hparams) if args.hparams else {}
    where = str(args.hparams)
    obs = args.obs or sections(user, env, "paper", where).get("obs") or algo.default_obs(env)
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
        (where, sections(user, env, obs, where)),
        ("the command line", flags),
        ("--set", parse_set(args.set)),
    ]
    run, algo_cfg = resolve(algo.config_class(), RunConfig(algo_name, env), overrides, env, obs)
    if not run.run:
        run = RunConfig(**{**run.to_dict(), "run": default_run_name(run)})
    print(platform.banner(run.platform, args.platform or "auto", run.algo))
    summary = train(run, algo_cfg, overwrite=args.overwrite, quiet=args.quiet)
    return _report(summary, Path(run.runs_dir) / run.run)


def _check_resume_flags(args, run: RunConfig, algo_cfg) -> None:
    """Refuse run-describing flags that differ from the resumed run's saved config."""
    saved = {**run.to_dict(), "num_envs": getattr(algo_cfg, "num_envs", None), "hparams": None}
    differ = []
    for key in RESUME_FLAGS:
        value = getattr(args, key)
        if value is None or (key == "platform" and value == "auto"):
            continue
        if value != saved[key]:
            differ.append(f"--{key.replace('_', '-')} {value} (saved: {saved[key]})")
    if differ:
        raise ConfigError(
            f"--resume continues {run.run}'s saved config: drop {', '.join(differ)}; "
            "--steps and --set change a resumed run"
        )


def _latest_note(run_dir: Path) -> str:
    """`` (runs/latest points to it: ...)`` when ``<runs-dir>/latest`` is this run."""
    from mjx_reach.invocation import LATEST

    latest = run_dir.parent / LATEST
    if not latest.is_symlink() or latest.resolve() != run_dir.resolve():
        return ""
    make = run_dir.parent.resolve() == Path("runs").resolve()  # the Makefile's runs dir
    uses = "make eval, make render and make report use it" if make else "--run latest names it"
    return f" ({latest} points to it: {uses})"


def _report(summary: dict, run_dir: Path) -> int:
    m = summary["eval_mean"]
    print(f"run directory: {run_dir}{_latest_note(run_dir)}")
    print(
        f"train wall time: {summary['train_wall_s']:.1f} s for {len(summary['seeds'])} seed(s)"
        + (f" (compile {summary['compile_s']:.1f} s)" if summary.get("compile_s") else "")
    )
    print(
        "deterministic eval ({:.0f} episodes/seed): study return (−d²) {:.3f}  "
        "SR@50 {:.2f}  SR@20 {:.2f}  SR@10 {:.2f}  SR@5 {:.2f}".format(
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

    if args.run is not None:  # it writes runs/<RUN>/render/
        run_path(args.runs_dir, args.run)
    return cli(args)


def cmd_view(args) -> int:
    from mjx_reach.render import view

    view(args.policy, args.episodes, args.goal_seed)
    return 0


def add_best_parser(sub) -> None:
    """``best RUN``: the run's seed with the best evaluation return (``eval.robot``)."""
    p = sub.add_parser("best", help="the run's best seed by evaluation return (for the robot)")
    p.add_argument("run", help="run name (directory under --runs-dir)")
    p.add_argument("--runs-dir", type=Path, default=Path("runs"), help="where runs are")


def cmd_best(args) -> int:
    from eval.robot import cmd_best as run

    return run(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mjx-reach",
        description=__doc__,
        epilog=f"exit codes:\n{exit_codes()}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)
    add_train_parser(sub)
    add_eval_parsers(sub)
    add_render_parsers(sub)
    add_tune_parser(sub)
    add_study_parser(sub)
    add_best_parser(sub)
    return parser


COMMANDS = {
    "train": cmd_train,
    "eval": cmd_eval,
    "report": cmd_report,
    "robustness": cmd_robustness,
    "render": cmd_render,
    "view": cmd_view,
    "tune": cmd_tune,
    "study": cmd_study,
    "best": cmd_best,
}


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand; its exit code (``train.runner.EXIT_CODES``): every failure ends in
    one line on stderr, never a traceback (a bug's is saved to a file the line names)."""
    from train.runner import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_IO, RunStopped

    args = build_parser().parse_args(argv)
    name = f"mjx-reach {args.command}"
    try:
        return COMMANDS[args.command](args)
    except RunStopped as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return exc.code
    except KeyboardInterrupt:  # train and tune say what they kept (RunStopped); others stop
        print(f"{name}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        if is_bad_input(exc):
            print(f"{name}: error: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        if isinstance(exc, OSError):
            print(f"{name}: error: {io_error_line(exc)}", file=sys.stderr)
            return EXIT_IO
        saved = _save_traceback(args.command)
        what = (str(exc).strip().splitlines() or [""])[0][:200]
        print(
            f"{name}: internal error ({type(exc).__name__}: {what}); this is a bug in mjx-reach, "
            f"not in your input: the traceback is in {saved}",
            file=sys.stderr,
        )
        return EXIT_INTERNAL


def _save_traceback(command: str) -> str:
    """Write the traceback being handled to a temporary file; its path (or why not)."""
    import tempfile
    import traceback

    try:
        fd, path = tempfile.mkstemp(prefix=f"mjx-reach-{command}-", suffix=".traceback.txt")
        with open(fd, "w") as f:
            f.write(f"mjx-reach {' '.join(sys.argv[1:])}\n\n{traceback.format_exc()}")
    except OSError as exc:
        return f"(nowhere: it could not be saved: {exc.strerror or exc})"
    return path


if __name__ == "__main__":
    raise SystemExit(main())
