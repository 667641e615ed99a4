"""``mjx-reach`` command line: train, tune, eval, report, robustness, render, view, best, study.

The one front door: every subcommand's options, the library function each one calls, and the
exit code of each way a command ends. Nothing in the package imports this module; the
libraries it calls take plain keyword arguments.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mjx_reach.errors import ConfigError, io_error_line
from mjx_reach.rundir import check_name
from train import study, tune

EXIT_OK = 0
EXIT_UNFINISHED = 1  # mjx-reach study: a cell failed or its time limit stopped it
EXIT_BAD_INPUT = 2  # a ConfigError: bad flag, key, value or file, or a run another process writes
EXIT_NON_FINITE = 3  # the NaN guard stopped training (last good checkpoint kept)
EXIT_INTERNAL = 70  # a bug: any other exception (traceback saved to a file)
EXIT_IO = 74  # a read or write failed (disk full, I/O error): last good checkpoint kept
EXIT_INTERRUPTED = 130  # Ctrl-C (last checkpoint kept)
EXIT_CODES = {
    EXIT_OK: "success (or a finished run: nothing to do)",
    EXIT_UNFINISHED: "study: a cell failed or the time limit stopped it (rerun to resume)",
    EXIT_BAD_INPUT: "bad input, or a run another process writes: one line naming it, the fix",
    EXIT_NON_FINITE: "NaN/inf in every seed: last good checkpoint kept, policies exported",
    EXIT_INTERNAL: "internal error (a bug): one line and the path of the saved traceback",
    EXIT_IO: "disk full or I/O error: the path and its free space; last good checkpoint kept",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C): last checkpoint kept, policies exported",
}

BAD_INPUT_TYPES = (
    ("hardware.policy", "PolicyFileError"),
    ("eval.robot", "RobotLogError"),
)
"""The project's other exception types for bad user input (``module``, ``class``), beside
``ConfigError``: modules that cannot import ``mjx_reach`` (``hardware/``) or raise them for
files a user names. Looked up once their module is imported (none is, to build the parser)."""

TRAIN_EPILOG = """\
a run name is one path component (letters, digits, '.', '_', '-'); one that exists is refused
unless --resume continues it or --overwrite starts it again (--overwrite deletes only a run
made by mjx-reach). One process writes a run at a time: a second is refused, naming the first.
Ctrl-C stops after the running chunk (twice: at once), keeps the last checkpoint, exports its
policies and prints the command that resumes the run.

exit codes:
{codes}"""

EVAL_SEED_HELP = "seed of the episodes' goals (default: eval.rollout.EVAL_SEED, as training's)"


def exit_codes() -> str:
    """The exit codes of every ``mjx-reach`` command, for ``--help``."""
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


def cmd_train(args) -> int:
    from train import runner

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
        summary, run_dir = runner.resume_run(
            args.run,
            runs_dir=args.runs_dir,
            steps=args.steps,
            sets=args.set,
            quiet=args.quiet,
            algo=args.algo,
            env=args.env,
            obs=args.obs,
            seeds=args.seeds,
            seed=args.seed,
            num_envs=args.num_envs,
            hparams=args.hparams,
            platform=args.platform,
        )
    else:
        summary, run_dir = runner.start_run(
            algo=args.algo,
            env=args.env,
            obs=args.obs,
            hparams=args.hparams,
            seeds=args.seeds,
            seed=args.seed,
            steps=args.steps,
            num_envs=args.num_envs,
            run=args.run,
            runs_dir=args.runs_dir,
            platform=args.platform,
            sets=args.set,
            overwrite=args.overwrite,
            quiet=args.quiet,
        )
    _report(summary, run_dir)
    return EXIT_OK


def _latest_note(run_dir: Path) -> str:
    """`` (runs/latest points to it: ...)`` when ``<runs-dir>/latest`` is this run."""
    from mjx_reach.invocation import LATEST

    latest = run_dir.parent / LATEST
    if not latest.is_symlink() or latest.resolve() != run_dir.resolve():
        return ""
    make = run_dir.parent.resolve() == Path("runs").resolve()  # the Makefile's runs dir
    uses = "make eval, make render and make report use it" if make else "--run latest names it"
    return f" ({latest} points to it: {uses})"


def _report(summary: dict, run_dir: Path) -> None:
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


def add_tune_parser(sub) -> None:
    p = sub.add_parser("tune", help="tune hyperparameters with Optuna (TPE + median pruner)")
    p.add_argument("--algo", default="ppo", help="algorithm (JAX or SB3 name)")
    p.add_argument("--env", default="WidowxReach-Fixed-v0", help="registered env name")
    p.add_argument(
        "--obs", default=None, help="observation layout: paper | goal | goal_base | dict"
    )
    p.add_argument("--trials", type=int, default=100, help="trials in the study, in all")
    p.add_argument("--steps", type=int, default=None, help="env steps per trial")
    p.add_argument("--study", default=None, help="study name (default <algo>_<env>_<obs>)")
    p.add_argument(
        "--storage", default=None, help="RDB URL (default sqlite:///runs/tune/<study>.db)"
    )
    p.add_argument("--workers", type=int, default=1, help="worker processes sharing the study")
    p.add_argument(
        "--batch",
        type=int,
        default=1,
        help=f"JAX: trials per round, trained in one compiled program (at most {tune.MAX_BATCH})",
    )
    p.add_argument(
        "--objective",
        choices=("return", "multi"),
        default="return",
        help="return (the mean −d² evaluation return) or multi: (return, SR@20)",
    )
    p.add_argument("--search", type=Path, default=None, help="search-space YAML")
    p.add_argument("--hparams", type=Path, default=None, help="fixed hyperparameter YAML")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="fix any config key (repeatable)",
    )
    p.add_argument(
        "--startup-trials",
        type=int,
        default=None,
        help="median pruner: finished trials before it prunes (default: one round, --batch)",
    )
    p.add_argument(
        "--warmup-chunks", type=int, default=1, help="median pruner: reports before it prunes"
    )
    p.add_argument("--eval-episodes", type=int, default=100, help="deterministic episodes")
    p.add_argument(
        "--evaluations", type=int, default=5, help="JAX: evaluations reported during a trial"
    )
    p.add_argument(
        "--report-episodes", type=int, default=10, help="JAX: episodes of each reported evaluation"
    )
    p.add_argument("--seed", type=int, default=0, help="training seed of every trial")
    p.add_argument("--out", type=Path, default=None, help="best-parameters YAML path")
    p.add_argument(
        "--fail-stale",
        action="store_true",
        help="also fail (and retry) running trials of sessions without heartbeats, "
        f"{tune.GRACE} heartbeats old",
    )
    p.add_argument(
        "--heartbeat",
        type=int,
        default=tune.HEARTBEAT_S,
        metavar="S",
        help=f"seconds between heartbeats; a trial silent for {tune.GRACE}x this is retried",
    )
    p.add_argument(
        "--enqueue",
        action="append",
        default=[],
        metavar="KEY=VALUE,...",
        help="evaluate these values first (repeatable, one trial each)",
    )


def cmd_tune(args) -> int:
    path = tune.tune(
        algo=args.algo,
        env=args.env,
        obs=args.obs,
        trials=args.trials,
        steps=args.steps,
        study=args.study,
        storage=args.storage,
        workers=args.workers,
        batch=args.batch,
        objective=args.objective,
        search=args.search,
        hparams=args.hparams,
        sets=args.set,
        startup_trials=args.startup_trials,
        warmup_chunks=args.warmup_chunks,
        eval_episodes=args.eval_episodes,
        evaluations=args.evaluations,
        report_episodes=args.report_episodes,
        seed=args.seed,
        out=args.out,
        fail_silent=args.fail_stale,
        heartbeat=args.heartbeat,
        enqueue=args.enqueue,
    )
    print(f"best hyperparameters: {path}")
    return EXIT_OK


def add_eval_parsers(sub) -> None:
    """``eval``, ``report`` and ``robustness`` (``eval/``)."""
    p = sub.add_parser("eval", help="evaluate a run's policy files (deterministic episodes)")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--run", help="run name (directory under --runs-dir)")
    what.add_argument("--policy", type=Path, help="one exported policy file instead of a run")
    p.add_argument("--runs-dir", type=Path, default=Path("runs"), help="where runs are")
    p.add_argument("--backend", default="mjx", help="mjx | mujoco | pybullet")
    p.add_argument("--episodes", type=int, default=100, help="episodes per seed")
    p.add_argument("--env", default=None, help="refuse policies trained for another env")
    p.add_argument("--eval-seed", type=int, default=None, help=EVAL_SEED_HELP)

    p = sub.add_parser("report", help="the study's tables, learning curves and transfer table")
    p.add_argument("--runs", required=True, help='run names, space separated: "A B C"')
    p.add_argument("--runs-dir", type=Path, default=Path("runs"), help="where runs are")
    p.add_argument("--out", type=Path, default=Path("runs/report"), help="output directory")
    p.add_argument("--episodes", type=int, default=100, help="episodes per seed")
    p.add_argument("--no-transfer", action="store_true", help="skip the PyBullet transfer table")
    p.add_argument("--eval-seed", type=int, default=None, help=EVAL_SEED_HELP)
    p.add_argument("--robot-logs", default="", help="mjx-reach-robot run --log dirs: Env3/Env4")

    p = sub.add_parser("robustness", help="runs on nominal/randomised MJX, PyBullet, emulator")
    p.add_argument("--runs", required=True, help='run names, space separated: "A B"')
    p.add_argument("--runs-dir", type=Path, default=Path("runs"), help="where runs are")
    p.add_argument("--out", type=Path, default=Path("runs/report"), help="output directory")
    p.add_argument("--episodes", type=int, default=100, help="simulator episodes per seed")
    p.add_argument("--emulator-episodes", type=int, default=5, help="emulator episodes per seed")
    p.add_argument("--latency", type=int, default=1, help="emulator action delay (steps)")
    p.add_argument("--eval-seed", type=int, default=None, help=EVAL_SEED_HELP)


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


def cmd_eval(args) -> int:
    from eval.report import evaluate_to_files

    written = evaluate_to_files(
        run=args.run,
        policy=args.policy,
        runs_dir=args.runs_dir,
        backend=args.backend,
        episodes=args.episodes,
        env=args.env,
        eval_seed=_eval_seed(args),
    )
    _print_table(*written)
    return EXIT_OK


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
    return EXIT_OK


def cmd_robustness(args) -> int:
    from eval.robustness import robustness, write_robustness

    rows = robustness(
        _run_dirs(args), args.episodes, args.emulator_episodes, args.latency, _eval_seed(args)
    )
    _print_table(*write_robustness(rows, args.out, args.latency))
    return EXIT_OK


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
    from mjx_reach.render import render

    written = render(
        run=args.run,
        policy=args.policy,
        runs_dir=args.runs_dir,
        seed=args.seed,
        episodes=args.episodes,
        goal_seed=args.goal_seed,
        backend=args.backend,
        grid=args.grid,
        replay=args.replay,
        out=args.out,
        gif=not args.no_gif,
    )
    print("\n".join(map(str, written)))
    return EXIT_OK


def cmd_view(args) -> int:
    from mjx_reach.render import view

    view(args.policy, args.episodes, args.goal_seed)
    return EXIT_OK


def add_best_parser(sub) -> None:
    """``best RUN``: the run's seed with the best evaluation return (``eval.robot``)."""
    p = sub.add_parser("best", help="the run's best seed by evaluation return (for the robot)")
    p.add_argument("run", help="run name (directory under --runs-dir)")
    p.add_argument("--runs-dir", type=Path, default=Path("runs"), help="where runs are")


def cmd_best(args) -> int:
    from eval.robot import best_seed

    best = best_seed(args.runs_dir / args.run)
    print(f"seed {best['seed']} (return {best['return']:.4f}): {best['policy']}")
    return EXIT_OK


def add_study_parser(sub) -> None:
    p = sub.add_parser(
        "study",
        help="the study's protocol: tune, train and evaluate its 18 cells, write the page",
        description=study.__doc__.split("\n\n")[0],
    )
    p.add_argument("--algos", nargs="+", help=f"only these ({', '.join(study.ALGOS)})")
    p.add_argument("--envs", nargs="+", choices=list(study.ENVS), help="only these envs")
    p.add_argument(
        "--families",
        nargs="+",
        metavar="FAMILY",
        help=f"only these families of rows ({', '.join(study.FAMILIES)}; default all): study = "
        "the study's protocol, mjx = the bundled settings, untuned, raw files in <out>/mjx/, "
        "sb3 = SB3 on the study cells' settings and tuned values, raw files in <out>/sb3/",
    )
    p.add_argument("--seeds", type=int, help="seeds per cell (default: the scale's)")
    p.add_argument("--steps", type=int, help="env steps per seed")
    p.add_argument("--trials", type=int, help="Optuna trials per cell")
    p.add_argument("--episodes", type=int, help="evaluation episodes per seed")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="raw outputs per cell (default: docs/results at full scale, runs/study/results "
        "with --tiny or any reduced setting); the page is written beside it as <out>.md",
    )
    p.add_argument("--work", type=Path, default=study.WORK, help="run directories")
    p.add_argument("--tiny", action="store_true", help="CPU smoke test (tiny sizes, 2 seeds)")
    p.add_argument("--report-only", action="store_true", help="rewrite the page from --out")
    p.add_argument("--time-limit", type=float, help="start no phase after this many seconds")
    p.add_argument(
        "--commit", action="store_true", help="git-commit each finished cell's outputs and page"
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="cells run at once, each in its own process on its share of the cores (default 1)",
    )
    p.add_argument(
        "--no-pages",
        dest="pages",
        action="store_false",
        help="write no page (the cell processes of --jobs: their parent writes it)",
    )


def cmd_study(args) -> int:
    request = study.StudyRequest(
        algo_names=args.algos,
        env_names=args.envs,
        seeds=args.seeds,
        steps=args.steps,
        trials=args.trials,
        episodes=args.episodes,
        out=args.out,
        time_limit=args.time_limit,
        work=args.work,
        tiny=args.tiny,
        commit=args.commit,
        family_names=args.families,
        jobs=args.jobs,
        pages=args.pages,
    )
    finished = study.run_study(request, report_only=args.report_only)
    return EXIT_OK if finished else EXIT_UNFINISHED


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mjx-reach",
        description=__doc__.split("\n\n")[0],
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


def is_bad_input(exc: BaseException) -> bool:
    """True for a ``ConfigError`` or another of the project's bad-input types, whose message
    names the problem; anything else is a bug or an environment failure, not the user's."""
    if isinstance(exc, ConfigError):
        return True
    for module, name in BAD_INPUT_TYPES:  # raised only once their module is imported
        cls = getattr(sys.modules.get(module), name, None)
        if cls is not None and isinstance(exc, cls):
            return True
    return False


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand; its exit code (``EXIT_CODES``): every failure ends in one line on
    stderr, never a traceback (a bug's is saved to a file the line names)."""
    from train.runner import Interrupted, NotFinite, RunStopped, WriteFailed

    stopped = {Interrupted: EXIT_INTERRUPTED, NotFinite: EXIT_NON_FINITE, WriteFailed: EXIT_IO}
    args = build_parser().parse_args(argv)
    name = f"mjx-reach {args.command}"
    try:
        return COMMANDS[args.command](args)
    except RunStopped as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return stopped[type(exc)]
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
