"""A training run's life: its directory, config, training, evaluation, export and summary.

``train(run, algo_cfg)`` serves every algorithm of ``train.algos``. JAX trainers run
``train.loop.train`` (all seeds in one compiled program; curves, progress, checkpoints and the
NaN guard between chunks); SB3 baselines train one process per seed (``train.sb3``). Both end
in policy files, the same evaluation of those files (``mjx-reach eval``'s: the study's −d²,
``EVAL_SEED``'s goals; what the robot runs is what is scored) and ``summary.json``.

A run directory holds one run only: an existing one is refused unless resumed (``resume``) or
started again (``overwrite``), and a start that fails before anything is worth keeping removes
what it created. Its name stays a name inside the runs root, one process writes it at a time
and ``--overwrite`` deletes only a marked run (``mjx_reach.rundir``). Ctrl-C and non-finite
values end the run with ``RunStopped`` (``Interrupted``, ``NotFinite``): the last good checkpoint
is kept, its policies are exported and the message says how to resume; a failed write (disk
full, I/O error) ends it the same way (``WriteFailed``), keeping the last good checkpoint, with
the path and its free space.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import operator
import os
import platform
import shutil
import signal
import sys
import threading
import time
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import yaml

from eval.evaluate import Run, evaluate_run
from hardware.metrics import over_seeds
from hardware.policy import load_policy
from hardware.validation import filled_fields
from mjx_reach import rundir
from mjx_reach.errors import ConfigError, io_error_line
from mjx_reach.invocation import LATEST
from train import algos, loop, parallel
from train.checkpoint import DIGEST, Checkpointer
from train.common import init_batch, make_env
from train.config import (
    RunConfig,
    apply,
    bundled_obs,
    load_yaml,
    parse_set,
    parse_yaml,
    plain,
    read_text,
    resolve,
    sections,
    split,
    validate,
)
from train.export import export_policy, record_metrics
from train.logger import CurveLogger, TrainingProgress
from train.loop import NonFiniteError
from train.platform import banner

PACKAGES = (
    "jax",
    "jaxlib",
    "flax",
    "optax",
    "mujoco",
    "mujoco-mjx",
    "brax",
    "orbax-checkpoint",
    "numpy",
    "mjx-reach",
)


class RunStopped(Exception):
    """Training ended early; ``str()`` is one line (what happened, what was kept, how to
    resume). Its subclass says why (the CLI gives each its exit code)."""


class Interrupted(RunStopped):
    """Ctrl-C stopped the run (or the tuning study); the message says what was kept."""


class NotFinite(RunStopped):
    """The NaN guard stopped training; the message says what was kept."""


class WriteFailed(RunStopped):
    """A read or write failed (disk full, I/O error); the message says what was kept."""


def default_run_name(run: RunConfig) -> str:
    env = run.env.removeprefix("WidowxReach-").removesuffix("-v0").lower()
    return f"{run.algo}_{env}_{run.obs}_{time.strftime('%Y%m%d-%H%M%S')}"


def run_dir_of(run: RunConfig) -> Path:
    """Where ``run`` lives: one directory for all processes of a multi-process run (on a
    filesystem they share); the primary writes its files, each process its checkpoint shards.
    A ``ConfigError`` for a name that is not one or a directory linked out of the runs root."""
    return rundir.run_path(run.runs_dir, run.run)


def resume_command(run: RunConfig) -> str:
    """The command that continues ``run``, runnable as printed (``mjx_reach.invocation``)."""
    from mjx_reach.invocation import command

    return command("train", "--resume", "--run", run.run, "--runs-dir", run.runs_dir)


def versions(extra: tuple[str, ...] = ()) -> dict:
    """``versions.json``: Python, the platform, ``PACKAGES``, the JAX devices, then ``extra``
    packages (an SB3 run's, ``train.sb3.PACKAGES``)."""
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in PACKAGES:
        out[name] = _version(name)
    out["devices"] = [str(d) for d in jax.devices()]
    for name in extra:
        out[name] = _version(name)
    return out


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def config_class(name: str) -> type:
    """The typed config dataclass that ``train.config.resolve`` fills for algorithm ``name``:
    a JAX trainer's ``Config``, or the one ``train.sb3`` makes from the SB3 class."""
    algo = algos.get(name)
    if algo.is_jax:
        return algo.load().Config
    from train import sb3

    return sb3.config_class(name)


def save_config(run_dir: Path, run: RunConfig, algo_cfg, changes: list | None = None) -> None:
    data = {"run": run.to_dict(), "algo": plain(algo_cfg.to_dict())}
    if changes:
        data["changes"] = changes
    text = yaml.dump(data, Dumper=_NoAliasDumper, sort_keys=False)
    rundir.write_text(run_dir / "config.yaml", text)


class _NoAliasDumper(yaml.SafeDumper):
    """Writes a value seen twice in full: a run's config.yaml holds no aliases, which the
    bounded loader (``train.config.parse_yaml``) refuses."""

    def ignore_aliases(self, data) -> bool:
        return True


def load_config(run_dir: Path):
    """``(run, algo_cfg)`` saved with a run, placed where the directory is now."""
    run, algo_cfg, _ = resume_config(run_dir)
    return run, algo_cfg


RESUMABLE_RUN_KEYS = {"total_steps", "eval_episodes", "checkpoint_every", "checkpoint_interval_s"}
"""Run keys ``--resume --set`` may change; algorithm keys: the config's ``DYNAMIC`` ones."""


def resume_config(run_dir: Path, overrides: dict | None = None):
    """The configs saved with a run, placed where the directory is now (for ``--resume``).

    ``overrides`` (``--set`` values) may change the run's length, evaluation and checkpointing
    and the algorithm's dynamic hyperparameters — what a resumed state can take; other keys
    are refused. Returns ``(run, algo_cfg, changes)``, ``changes`` the history to record.
    """
    run_dir = Path(run_dir)
    path = run_dir / "config.yaml"
    if not path.is_file():
        raise ConfigError(f"{run_dir} has no config.yaml: not a run directory to resume")
    try:
        data = parse_yaml(read_text(path, "run config"), str(path))
    except ConfigError as exc:
        raise ConfigError(f"{exc}: start the run again with --overwrite") from None
    if not isinstance(data, dict) or not isinstance(data.get("run"), dict):
        raise ConfigError(
            f"{path} is empty or not a run config: start the run again with --overwrite"
        )
    fields = {f.name for f in dataclasses.fields(RunConfig)}
    saved = {k: v for k, v in data["run"].items() if k in fields}
    run = apply(RunConfig(), saved, f"{path} (run)")
    run = dataclasses.replace(run, runs_dir=str(run_dir.parent), run=run_dir.name)
    cls = config_class(run.algo)
    # what the program wrote: fields it fills again (total_updates) and knobs an older version
    # carried that this algorithm never read (alpha_lr on TD3) are left out
    kept = {f.name for f in dataclasses.fields(cls)}
    kept -= set(filled_fields(cls))
    saved_algo = {k: v for k, v in (data.get("algo") or {}).items() if k in kept}
    algo_cfg = apply(cls(), saved_algo, f"{path} (algo)")
    changes = list(data.get("changes") or [])
    if overrides:
        run_vals, env_vals, algo_vals = split(overrides, algo_cfg, "--set", run.algo)
        fixed = (set(run_vals) - RESUMABLE_RUN_KEYS) | set(env_vals)
        fixed |= set(algo_vals) - set(getattr(algo_cfg, "DYNAMIC", ()))
        if fixed:
            allowed = sorted(RESUMABLE_RUN_KEYS | set(getattr(algo_cfg, "DYNAMIC", ())))
            raise ConfigError(
                f"--set {', '.join(sorted(fixed))} cannot change when resuming {run_dir.name} "
                f"(the saved state depends on it); resumable keys: {', '.join(allowed)}"
            )
        run = validate(apply(run, run_vals, "--set"), dict.fromkeys(run_vals, "--set"), "run")
        origin = dict.fromkeys(algo_vals, "--set")
        algo_cfg = validate(apply(algo_cfg, algo_vals, "--set"), origin, f"{run.algo} config")
        changes.append({"resumed": time.strftime("%Y-%m-%d %H:%M:%S"), "set": overrides})
    if algos.get(run.algo).is_jax:
        algo_cfg = algo_cfg.with_budget(run.total_steps)
    return run, algo_cfg, changes


def train(
    run: RunConfig,
    algo_cfg,
    *,
    resume: bool = False,
    overwrite: bool = False,
    quiet: bool = False,
    changes: list | None = None,
) -> dict:
    """Train ``run.seeds`` seeds of ``run.algo``; the summary dict (see the module docstring).

    Raises ``ConfigError`` for a run directory that exists (without ``resume`` or
    ``overwrite``) or is missing (with ``resume``), ``RunStopped`` when stopped early.
    """
    algo = algos.get(run.algo)
    if run.run == LATEST and not resume:
        raise ConfigError(
            f"--run {LATEST} names the run trained last (a link in the runs directory): "
            "pick another --run name, or add --resume to continue that run"
        )
    run_dir = run_dir_of(run)
    if resume and not run_dir.is_dir():
        raise ConfigError(f"no run directory {run_dir} to resume: check --run and --runs-dir")
    run_dir.mkdir(parents=True, exist_ok=True)
    primary = parallel.is_primary()  # writes for the run's other processes too
    with rundir.writer(run_dir) if primary else contextlib.nullcontext():
        _claim(run_dir, resume, overwrite)
        try:
            if algo.is_jax:
                return _train_jax(run, algo_cfg, run_dir, resume, quiet, changes)
            if resume:
                raise ConfigError(
                    f"{run_dir} is an SB3 baseline run; --resume covers the JAX trainers only: "
                    "start it again with --overwrite"
                )
            return _train_sb3(run, algo_cfg, run_dir, quiet)
        except RunStopped:
            raise
        except BaseException as exc:
            if not resume and primary and not has_checkpoint(run_dir):
                shutil.rmtree(run_dir, ignore_errors=True)  # a failed start leaves nothing
            if isinstance(exc, OSError):
                raise _write_failed(run, run_dir, exc) from None
            raise
        finally:
            if primary:
                point_latest(run_dir)


def _claim(run_dir: Path, resume: bool, overwrite: bool) -> None:
    """Make ``run_dir`` (locked by the primary) this run's: refuse a run that exists unless
    resumed or overwritten, clear it for ``overwrite``, mark it as a run."""
    remove = False
    if not resume and rundir.occupied(run_dir):
        if not overwrite:
            raise ConfigError(
                f"run directory {run_dir} already exists: --resume continues it, --overwrite "
                "starts it again, or pick another --run name"
            )
        remove = True
    parallel.sync("run directory checked")  # by every process, before the primary changes it
    if parallel.is_primary():
        if remove:
            rundir.clear(run_dir)
        rundir.mark(run_dir)
    parallel.sync("run directory cleared")


def point_latest(run_dir: Path) -> None:
    """Point ``<runs-dir>/latest`` (a relative symlink) at ``run_dir``, the run trained last,
    for ``--run latest`` and the make targets' default; a run that left nothing behind, a
    ``latest`` that is a real directory or a filesystem without symlinks change nothing."""
    link = run_dir.parent / LATEST
    if not run_dir.is_dir() or run_dir.name == LATEST or (link.exists() and not link.is_symlink()):
        return
    tmp = run_dir.parent / f".{LATEST}.{os.getpid()}"
    try:
        tmp.unlink(missing_ok=True)
        tmp.symlink_to(run_dir.name, target_is_directory=True)
        os.replace(tmp, link)  # atomic: a reader sees the old run or the new one
    except OSError:
        tmp.unlink(missing_ok=True)


def _write_failed(run: RunConfig, run_dir: Path, exc: OSError) -> RunStopped:
    """The one line for a write that failed (disk full, I/O error): where, the free space
    there, and what was kept."""
    steps = [
        int(p.parent.name)
        for p in (run_dir / "checkpoints").glob(f"*/{DIGEST}")
        if p.parent.name.isdigit()
    ]
    if steps:
        kept = f"checkpoint {max(steps)} is intact: free space, then {resume_command(run)}"
    else:
        kept = "no checkpoint was kept: free space and start the run again"
    return WriteFailed(f"error: {io_error_line(exc)}; {kept}")


def _train_jax(run, algo_cfg, run_dir: Path, resume: bool, quiet: bool, changes) -> dict:
    seeds = [run.seed + i for i in range(run.seeds)]
    cls = algos.get(run.algo).load()
    algo_cfg = algo_cfg.with_budget(run.total_steps)
    trainer = cls(make_env(run.env, run.env_kwargs()), algo_cfg)
    chunks = loop.num_chunks(trainer, run.total_steps)
    steps = chunks * trainer.steps_per_chunk
    ckpt = Checkpointer(run_dir / "checkpoints")
    done = (ckpt.latest() or 0) if resume else 0
    if resume and not done:
        ckpt.close()
        raise ConfigError(
            f"{run_dir} has no intact checkpoint to resume from: start it again with --overwrite"
        )
    if resume and done >= chunks and (summary := _finished(run_dir, steps)):
        ckpt.close()
        print(
            f"{run_dir} finished at {summary['total_steps_per_seed']:,} env steps per seed: "
            "nothing to do (--steps N with a larger N extends it)"
        )
        return summary
    if steps != run.total_steps:
        print(
            f"note: {run.algo} trains in chunks of {trainer.steps_per_chunk:,} env steps, so "
            f"{run.total_steps:,} steps per seed become {steps:,} (recorded in summary.json)"
        )
    primary = parallel.is_primary()  # other processes write only their checkpoint shards
    if primary and (not resume or changes):
        save_config(run_dir, run, algo_cfg, changes)
    if primary and not resume:
        rundir.write_text(run_dir / "versions.json", json.dumps(versions(), indent=2))

    hyper = jax.tree.map(lambda x: jnp.broadcast_to(x, (len(seeds),)), algo_cfg.hyper())
    keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
    resume_step = done * trainer.steps_per_chunk or None
    logger = CurveLogger(run_dir, seeds, resume_step) if primary else parallel.Discard()
    prior_wall = _prior_wall(run_dir) if resume else 0.0
    t0 = time.perf_counter()
    last_saved, last_saved_at = done, t0  # the chunk of the last checkpoint, and when

    def restore(state):
        return ckpt.restore(state) if done else (0, state)

    def progress(update: loop.Chunk) -> None:
        wall = prior_wall + time.perf_counter() - t0
        for i, seed in enumerate(seeds):
            row = {"env_steps": update.env_steps, "wall_time": round(wall, 3)}
            row.update({k: float(np.asarray(v)[i]) for k, v in update.metrics.items()})
            logger.log(seed, row)
        rate = trainer.steps_per_chunk * len(seeds) / max(update.seconds, 1e-9)
        bar.update(update.env_steps, update.metrics, rate)
        for name, why in update.diverged.items():
            kept = update.env_steps - trainer.steps_per_chunk
            print(
                f"warning: {name}: {why}; it stays at its last finite state (env step "
                f"{kept:,}) and the other seeds train on (summary.json: diverged)",
                file=sys.stderr,
            )

    def checkpoint(index: int, state) -> None:
        """Every ``checkpoint_every`` chunks once ``checkpoint_interval_s`` have passed since
        the last save (a save costs ~0.5 s, more than a CPU chunk may train), and at the end;
        every process takes the primary's decision (the save is collective)."""
        nonlocal last_saved, last_saved_at
        due = index % run.checkpoint_every == 0
        due &= time.perf_counter() - last_saved_at >= run.checkpoint_interval_s
        if parallel.agree(due) or index == chunks:
            ckpt.save(index, state)
            last_saved, last_saved_at = index, time.perf_counter()
            _write_wall(run_dir, prior_wall + time.perf_counter() - t0)

    stop = _StopOnSignal(quiet)
    try:
        with _progress(run, steps, done * trainer.steps_per_chunk, quiet) as bar, stop:
            result = loop.train(
                trainer,
                hyper,
                keys,
                chunks,
                restore=restore,
                progress_fn=progress,
                checkpoint_fn=checkpoint,
                should_stop=lambda _: stop.requested,
                row_names=[f"seed {s}" for s in seeds],
            )
    except (KeyboardInterrupt, NonFiniteError) as exc:
        logger.close()
        interrupted = isinstance(exc, KeyboardInterrupt)
        what = "interrupted" if interrupted else f"stopped: {exc}"
        stopped = Interrupted if interrupted else NotFinite
        _stop(run, trainer, seeds, run_dir, ckpt, keys, hyper, what, stopped, last_saved)
    logger.close()
    if result.chunks < chunks:  # a Ctrl-C asked to stop after the chunk that was running
        if last_saved != result.chunks:
            ckpt.save(result.chunks, result.state)
        _export(run, trainer, result.state, seeds, run_dir, {})
        ckpt.close()
        _write_wall(run_dir, prior_wall + result.wall_s)
        raise Interrupted(
            f"interrupted at env step {result.chunks * trainer.steps_per_chunk:,} of {steps:,}: "
            f"checkpoint kept, policies exported; resume: {resume_command(run)}"
        )
    ckpt.close()
    train_wall = prior_wall + result.wall_s
    _export(run, trainer, result.state, seeds, run_dir, {}, train_wall)
    per_seed = _evaluate_exported(run, run_dir, seeds, train_wall)
    extra = {"compile_s": result.compile_s, "amortised_wall_s_per_seed": train_wall / len(seeds)}
    if result.diverged:  # frozen at their last finite state while the others trained on
        extra["diverged"] = {k.removeprefix("seed "): why for k, why in result.diverged.items()}
    return write_summary(run, algo_cfg, run_dir, per_seed, train_wall, steps, extra)


def _progress(run: RunConfig, total: int, completed: int, quiet: bool) -> TrainingProgress:
    """The progress line of a JAX run, its return labelled with the run's training reward."""
    from mjx_reach.registry import env_config

    reward = env_config(run.env, **run.env_kwargs()).reward
    return TrainingProgress(_label(run), total, completed, reward=reward, quiet=quiet)


def _label(run: RunConfig) -> str:
    env = run.env.removeprefix("WidowxReach-").removesuffix("-v0").lower()
    return f"{run.algo} {env} x{run.seeds}"


class _StopOnSignal:
    """While active, the first Ctrl-C asks the loop to stop after its chunk; a second one
    interrupts at once (``KeyboardInterrupt``)."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self.requested = False

    def _handle(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print("\nstopping after this chunk (Ctrl-C again to stop now)", file=sys.stderr)

    def __enter__(self):
        self.previous = None
        if threading.current_thread() is threading.main_thread():  # signals reach it only
            self.previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc):
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


def _stop(run, trainer, seeds, run_dir, ckpt, keys, hyper, what: str, stopped, saved: int):
    """End a JAX run that stopped mid-chunk: export the last checkpoint's policies, or remove
    the run if nothing was saved yet; raise ``stopped`` (a ``RunStopped`` class)."""
    if not saved:
        ckpt.close()
        if parallel.is_primary():
            shutil.rmtree(run_dir, ignore_errors=True)
        raise stopped(f"{what} before the first checkpoint: nothing kept")
    like = jax.eval_shape(lambda: init_batch(trainer, keys, hyper))
    step, state = ckpt.restore(like)
    ckpt.close()
    _export(run, trainer, state, seeds, run_dir, {})
    raise stopped(
        f"{what}; checkpoint at env step {step * trainer.steps_per_chunk:,} kept, its "
        f"policies exported; resume: {resume_command(run)}"
    )


def _export(run, trainer, state, seeds, run_dir, per_seed: dict, train_wall=None) -> None:
    state = parallel.gather(state)  # every process takes part; then the primary writes
    if not parallel.is_primary():
        return
    for i, seed in enumerate(seeds):
        metrics = dict(per_seed.get(seed, {}))
        if train_wall is not None:
            metrics["train_wall_s"] = train_wall
        with rundir.naming(run_dir / f"seed_{seed}" / "policy.npz") as path:
            export_policy(
                path,
                trainer.export(jax.tree.map(operator.itemgetter(i), state)),
                algorithm=run.algo,
                seed=seed,
                env_name=run.env,
                env_kwargs=run.env_kwargs(),
                metrics=metrics,
            )


def _evaluate_exported(run, run_dir: Path, seeds: list[int], train_wall: float) -> dict:
    """Each seed's metrics of its exported policy file, scored as ``mjx-reach eval`` scores it
    (the file's JAX forward pass, the study's −d², ``EVAL_SEED``'s goals): ``summary.json``
    reports what the robot runs. The metrics are then recorded in each file's ``meta``."""
    parallel.sync("policies exported")  # every process reads the files the primary wrote
    paths = [run_dir / f"seed_{seed}" / "policy.npz" for seed in seeds]
    policies = [load_policy(path, env=run.env) for path in paths]
    scored = Run(run.run, run_dir, policies)
    per_seed = evaluate_run(scored, "mjx", run.eval_episodes, random=False).per_seed
    if parallel.is_primary():
        for seed, path, policy in zip(seeds, paths, policies, strict=True):
            with rundir.naming(path):
                record_metrics(path, policy, {**per_seed[seed], "train_wall_s": train_wall})
    return per_seed


def _train_sb3(run, algo_cfg, run_dir: Path, quiet: bool) -> dict:
    from train import sb3

    save_config(run_dir, run, algo_cfg)
    rundir.write_text(run_dir / "versions.json", json.dumps(versions(sb3.PACKAGES), indent=2))
    planned = sb3.planned_steps(run.algo, algo_cfg, run.total_steps)
    if planned != run.total_steps:
        print(
            f"note: {run.algo} trains whole rollouts, so {run.total_steps:,} steps per seed "
            f"become {planned:,} (recorded in summary.json)"
        )
    try:
        results, run_wall, workers = sb3.train_seeds(run, algo_cfg, quiet)
    except KeyboardInterrupt:
        shutil.rmtree(run_dir, ignore_errors=True)
        raise Interrupted(
            "interrupted; SB3 runs do not resume and nothing was kept: start it again"
        ) from None
    train_wall = max(r["train_wall_s"] for r in results)
    per_seed = {r["seed"]: r["metrics"] for r in results}
    extra = {
        "backend": algo_cfg.backend,
        "train_wall_s_per_seed": {r["seed"]: r["train_wall_s"] for r in results},
        "amortised_wall_s_per_seed": train_wall / len(results),
        "run_wall_s": run_wall,  # processes, set-up, training, evaluation, export
        "parallel_processes": workers,
        "compile_s": 0.0,
    }
    steps = max(r["steps"] for r in results)
    return write_summary(run, algo_cfg, run_dir, per_seed, train_wall, steps, extra)


def write_summary(run, algo_cfg, run_dir: Path, per_seed: dict, train_wall, steps, extra) -> dict:
    """``summary.json`` of a finished run, both families: the per-seed and over-seed metrics
    of the study's evaluation, the env steps actually trained and the wall times."""
    mean, std = over_seeds(per_seed)
    summary = {
        "algo": run.algo,
        "env": run.env,
        "obs": run.obs,
        "env_options": run.env_options,
        "seeds": sorted(per_seed),
        "total_steps_per_seed": steps,  # what was trained (whole chunks)
        "steps_requested": run.total_steps,
        "train_wall_s": train_wall,  # every seed trained for the whole batched run
        **extra,
        "eval": per_seed,
        "eval_mean": mean,
        "eval_std": std,
        "algo_config": plain(dataclasses.asdict(algo_cfg)),
    }
    if parallel.is_primary():
        rundir.write_text(run_dir / "summary.json", json.dumps(summary, indent=2, default=float))
    return summary


def _finished(run_dir: Path, steps: int) -> dict | None:
    """The summary of a run finished at ``steps`` env steps per seed, or None (no summary, or
    one of a shorter run whose extension stopped before its own summary was written)."""
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    return summary if summary.get("total_steps_per_seed") == steps else None


def has_checkpoint(run_dir: Path) -> bool:
    """True once a checkpoint step is saved in ``run_dir`` (Orbax makes the folder first)."""
    return any(p.name.isdigit() for p in (run_dir / "checkpoints").glob("*"))


def _write_wall(run_dir: Path, wall: float) -> None:
    if parallel.is_primary():
        rundir.write_text(run_dir / "wall_time.json", json.dumps({"train_wall_s": wall}))


def _prior_wall(run_dir: Path) -> float:
    path = run_dir / "wall_time.json"
    return json.loads(path.read_text())["train_wall_s"] if path.exists() else 0.0


def start_run(*, overwrite: bool = False, quiet: bool = False, **options) -> tuple[dict, Path]:
    """``mjx-reach train``: resolve a new run's configs (``resolve_run`` of ``options``, its
    keywords), print the platform banner and train it. ``(summary, run directory)``."""
    config, algo_cfg = resolve_run(**options)
    if not config.run:
        config = RunConfig(**{**config.to_dict(), "run": default_run_name(config)})
    print(banner(config.platform, options.get("platform") or "auto", config.algo))
    summary = train(config, algo_cfg, overwrite=overwrite, quiet=quiet)
    return summary, Path(config.runs_dir) / config.run


def resolve_run(
    *,
    algo: str | None = None,
    env: str | None = None,
    obs: str | None = None,
    hparams: Path | None = None,
    seeds: int | None = None,
    seed: int | None = None,
    steps: int | None = None,
    num_envs: int | None = None,
    run: str | None = None,
    runs_dir: str | None = None,
    platform: str | None = None,
    sets: Sequence[str] = (),
):
    """A new run's ``(run, algo_cfg)`` as ``mjx-reach train`` resolves them: bundled settings
    (and the CPU profile on a CPU) < ``hparams`` < the given values < ``sets``, ``KEY=VALUE``
    strings; None: not given (the observation: the bundled one of ``algo`` on ``env``)."""
    algo = algo or "ppo"
    env = env or "WidowxReach-Fixed-v0"
    algos.get(algo)  # an unknown name is refused before any file is read
    user = load_yaml(hparams) if hparams else {}
    where = str(hparams)
    obs = obs or sections(user, env, "paper", where).get("obs") or bundled_obs(algo, env)
    flags = {
        "seeds": seeds,
        "seed": seed,
        "total_steps": steps,
        "num_envs": num_envs,
        "run": run,
        "runs_dir": runs_dir,
        "obs": obs,
        "platform": platform,
    }
    flags = {k: v for k, v in flags.items() if v is not None}
    overrides = [
        (where, sections(user, env, obs, where)),
        ("the command line", flags),
        ("--set", parse_set(list(sets))),
    ]
    return resolve(config_class(algo), RunConfig(algo, env), overrides, env, obs)


def resume_run(
    run: str,
    *,
    runs_dir: str | None = None,
    steps: int | None = None,
    sets: Sequence[str] = (),
    quiet: bool = False,
    algo: str | None = None,
    env: str | None = None,
    obs: str | None = None,
    seeds: int | None = None,
    seed: int | None = None,
    num_envs: int | None = None,
    hparams: Path | None = None,
    platform: str | None = None,
) -> tuple[dict, Path]:
    """``mjx-reach train --resume``: continue run ``run`` (to ``steps`` env steps per seed, with
    the resumable ``sets``). The values that describe a run (``RESUME_FLAGS``, None: not given)
    may only repeat the saved config. ``(summary, run directory)``."""
    given = {
        "algo": algo,
        "env": env,
        "obs": obs,
        "seeds": seeds,
        "seed": seed,
        "num_envs": num_envs,
        "hparams": hparams,
        "platform": platform,
    }
    run_dir = rundir.run_path(runs_dir or "runs", run)
    if run_dir.is_dir() and parallel.is_primary():  # the primary alone locks a multi-process run
        rundir.ensure_free(run_dir)
    overrides = parse_set(list(sets))
    if steps is not None:
        overrides["total_steps"] = steps
    config, algo_cfg, changes = resume_config(run_dir, overrides)
    _check_resume_flags(given, config, algo_cfg)
    summary = train(config, algo_cfg, resume=True, quiet=quiet, changes=changes)
    return summary, run_dir


RESUME_FLAGS = ("algo", "env", "obs", "seeds", "seed", "num_envs", "hparams", "platform")
"""Values that describe a new run: with ``--resume`` they may only repeat the saved ones."""


def _check_resume_flags(given: dict, run: RunConfig, algo_cfg) -> None:
    """Refuse run-describing values that differ from the resumed run's saved config."""
    saved = {**run.to_dict(), "num_envs": getattr(algo_cfg, "num_envs", None), "hparams": None}
    differ = []
    for key in RESUME_FLAGS:
        value = given[key]
        if value is None or (key == "platform" and value == "auto"):
            continue
        if value != saved[key]:
            differ.append(f"--{key.replace('_', '-')} {value} (saved: {saved[key]})")
    if differ:
        raise ConfigError(
            f"--resume continues {run.run}'s saved config: drop {', '.join(differ)}; "
            "--steps and --set change a resumed run"
        )
