"""Optuna tuning for every algorithm (``mjx-reach tune``), as the study: TPE + median pruner.

A trial resolves its config exactly as ``mjx-reach train`` does, with the trial's values from
the search space (``train/search/<algo>.yaml``) on top, and trains one seed. JAX trials run in
rounds of at most ``MAX_BATCH`` trials trained in one compiled program; TPE (``constant_liar``)
sees every finished round before it samples the next. During a JAX trial the evaluation return
(``--report-episodes`` episodes at ``--evaluations`` points) is reported, so the median pruner
stops trials that trail the median of finished ones at the same env step (from the second round
on: no trial of the first has finished when it reports). The objective is the mean return of the
deterministic evaluation that training and ``mjx-reach eval`` print (``train.loop.evaluate``:
the study's −d² whatever the training reward, the goals of ``EVAL_SEED``), nothing added, or
(return, SR@20) as two objectives (``--objective multi``; Optuna cannot prune multi-objective
trials). SB3 trials report their training return. Every trial prints one line; after the first
round the study's remaining time is estimated.

Studies live in an RDB storage — SQLite under ``runs/tune/`` by default, any SQLAlchemy URL via
``--storage`` — so several worker processes (``--workers`` or separate commands) share one study,
and a rerun resumes it: ``--trials`` is the study's total (running trials count, so workers never
overshoot it). JAX algorithms train ``--batch`` trials in one compiled program (the config's
dynamic fields vmapped; the search space may then hold dynamic fields only). The best values are
written as a hyperparameter YAML for ``mjx-reach train --hparams``.

Trials never strand: a worker records a heartbeat for each of its trials every ``--heartbeat``
seconds (Optuna's RDB heartbeat); a running trial whose heartbeat is ``GRACE`` intervals old
belongs to a killed worker, and the living ones fail it and run it again (Optuna's retry
callback), so a killed worker costs its trial's work, nothing more. Workers end once the study
holds ``--trials`` finished ones and none is running.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import socket
import threading
import time
import warnings
from collections.abc import Sequence
from datetime import datetime, timedelta
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import yaml

from mjx_reach.rundir import check_name
from train import algos
from train.config import (
    ConfigError,
    RunConfig,
    at_least,
    bundled_obs,
    check_flags,
    check_storage,
    load_yaml,
    parse_set,
    resolve,
    sections,
)

MAX_BATCH = 10
"""Trials per round at most: TPE samples a round before it sees any of that round's results."""
HEARTBEAT_S = 10
"""Default seconds between a running trial's heartbeats (``--heartbeat``)."""
GRACE = 3
"""Heartbeat intervals after which a running trial's worker counts as dead."""
MAX_RETRY = 3
"""Times a trial whose worker died is run again."""
WAIT_S = 2
"""Seconds between looks at the study of a worker waiting for the running trials to end."""


def load_space(path: Path, env: str, obs: str) -> dict:
    """A search space: ``name: {low, high[, log, step]}``, ``name: {choices: [...]}`` or
    ``name: {same_as: other}`` (one sampled value for both, as SB2's single learning rate)."""
    space = sections(load_yaml(path), env, obs)
    for name, spec in space.items():
        keys = set(spec) if isinstance(spec, dict) else set()
        if "same_as" in keys:
            target = spec["same_as"]
            if target not in space or "same_as" in space[target]:
                raise ConfigError(f"{path}: {name}: same_as names {target!r}, not a sampled entry")
        elif "choices" not in keys and not {"low", "high"} <= keys:
            raise ConfigError(f"{path}: {name} needs 'choices', 'low' and 'high', or 'same_as'")
    return space


def suggest(trial, space: dict) -> dict:
    """The trial's values for every entry of ``space`` (``same_as`` entries copy theirs)."""
    out = {}
    for name, spec in space.items():
        if "same_as" in spec:
            continue
        if "choices" in spec:
            out[name] = trial.suggest_categorical(name, spec["choices"])
        elif isinstance(spec["low"], int) and isinstance(spec["high"], int):
            out[name] = trial.suggest_int(
                name,
                spec["low"],
                spec["high"],
                step=spec.get("step", 1),
                log=spec.get("log", False),
            )
        else:
            out[name] = trial.suggest_float(
                name, float(spec["low"]), float(spec["high"]), log=spec.get("log", False)
            )
    for name, spec in space.items():
        if "same_as" in spec:
            out[name] = out[spec["same_as"]]
    return out


@dataclasses.dataclass
class Tuning:
    """Everything a worker process needs (picklable)."""

    algo: str
    env: str
    obs: str
    study: str
    storage: str
    trials: int
    batch: int
    multi: bool
    space: dict
    fixed: list[dict]  # override layers, as ``mjx-reach train`` resolves them
    startup_trials: int
    warmup_chunks: int
    seed: int
    evaluations: int = 5
    report_episodes: int = 10
    resolver: object = None  # picklable ``(values, run_name) -> (run, cfg)``: the study's cells
    heartbeat: int = HEARTBEAT_S

    def is_sb3(self) -> bool:
        return not algos.get(self.algo).is_jax

    def config_class(self):
        from train.runner import config_class

        return config_class(self.algo)

    def resolve(self, values: dict, run_name: str = ""):
        if self.resolver is not None:
            return self.resolver(values, run_name)
        run = RunConfig(algo=self.algo, env=self.env, runs_dir=str(Path("runs") / "tune"))
        flags = {
            "run": f"{self.study}/{run_name}" if run_name else "",
            "obs": self.obs,
            "seed": self.seed,
            "seeds": 1,
        }
        return resolve(self.config_class(), run, [*self.fixed, flags, values], self.env, self.obs)

    def open(self):
        import optuna

        # seeded: a rerun suggests the same trials; constant_liar: a round's trials spread out
        sampler = optuna.samplers.TPESampler(seed=self.seed, constant_liar=True)
        pruner = optuna.pruners.MedianPruner(
            n_startup_trials=self.startup_trials, n_warmup_steps=self.warmup_chunks
        )
        return optuna.load_study(
            study_name=self.study, storage=self.rdb(), sampler=sampler, pruner=pruner
        )

    def rdb(self):
        """The study's storage with heartbeats on: trials of dead workers are retried."""
        import optuna

        with warnings.catch_warnings():  # heartbeats are "experimental" in Optuna
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return optuna.storages.RDBStorage(
                self.storage,
                heartbeat_interval=self.heartbeat,
                grace_period=GRACE * self.heartbeat,
                heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(
                    max_retry=MAX_RETRY
                ),
            )


def _started(study) -> int:
    from optuna.trial import TrialState

    states = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING)
    return len(study.get_trials(deepcopy=False, states=states))


def _values(tuning: Tuning, metrics: dict):
    if tuning.multi:
        return [metrics["return"], metrics["success_20mm"]]
    return metrics["return"]


def _report(tuning: Tuning, trial, chunk: int, value: float) -> bool:
    """Report a return at ``chunk`` (a step index); True when the pruner says stop."""
    if tuning.multi or not math.isfinite(value):
        return False
    from optuna.exceptions import UpdateFinishedTrialError

    try:
        trial.report(value, chunk)
    except UpdateFinishedTrialError:  # failed by another worker: its result would be dropped
        return True
    return trial.should_prune()


def _finish(study, tuning: Tuning, trial, metrics: dict | None, pruned: bool) -> None:
    """Tell the study how ``trial`` ended, and print its line."""
    from optuna.exceptions import UpdateFinishedTrialError

    try:
        _tell(study, tuning, trial, metrics, pruned)
    except UpdateFinishedTrialError:
        print(
            f"trial {trial.number}: dropped: another worker failed it (no heartbeat for "
            f"{GRACE * tuning.heartbeat} s) and runs it again",
            flush=True,
        )


def _tell(study, tuning: Tuning, trial, metrics: dict | None, pruned: bool) -> None:
    from optuna.trial import TrialState

    params = " ".join(f"{k}={_short(v)}" for k, v in trial.params.items())
    if pruned:
        study.tell(trial, state=TrialState.PRUNED)
        print(f"trial {trial.number}: pruned  {params}", flush=True)
        return
    values = _values(tuning, metrics)
    if not np.all(np.isfinite(values)):
        study.tell(trial, state=TrialState.FAIL)
        print(f"trial {trial.number}: failed (non-finite return)  {params}", flush=True)
        return
    for key, value in metrics.items():
        trial.set_user_attr(key, value)
    study.tell(trial, values)
    print(
        f"trial {trial.number}: return {metrics['return']:.3f} SR@20 "
        f"{metrics['success_20mm']:.2f} SR@5 {metrics['success_5mm']:.2f}  {params}",
        flush=True,
    )


def _short(value) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def sb3_trial(study, tuning: Tuning, trial, eval_episodes: int) -> None:
    """One SB3 trial in this process (its run directory under ``runs/tune/<study>/``)."""
    from train import sb3

    run, cfg = tuning.resolve(suggest(trial, tuning.space), f"trial_{trial.number}")
    run = dataclasses.replace(run, eval_episodes=eval_episodes)
    chunks = iter(range(1, 1 << 30))

    def sink(row: dict) -> bool:
        return not _report(tuning, trial, next(chunks), row["return"])

    result = sb3.train_seed(run, cfg.to_dict(), run.seed, sink=sink)
    _finish(study, tuning, trial, result.get("metrics"), result["stopped"])


def jax_trials(study, tuning: Tuning, trials: list, eval_episodes: int) -> None:
    """A batch of JAX trials trained together (``train.loop``, dynamic fields vmapped over a
    leading axis), pruned chunk by chunk and evaluated together."""
    import jax
    import jax.numpy as jnp

    from train import loop
    from train.common import make_env, stack_trees

    configs = [tuning.resolve(suggest(t, tuning.space)) for t in trials]
    run, cfg = configs[0]
    dynamic = set(cfg.DYNAMIC)
    for other_run, other in configs[1:]:
        differ = {k for k, v in other.to_dict().items() if v != getattr(cfg, k)} - dynamic
        differ |= {"run or env settings"} if other_run != run else set()
        if differ:
            raise ConfigError(
                f"batched trials may differ in dynamic fields only "
                f"({', '.join(sorted(dynamic))}), not {sorted(differ)}"
            )
    hyper = stack_trees([c.hyper() for _, c in configs])
    cfg = cfg.with_budget(run.total_steps)
    trainer = algos.get(run.algo).load()(make_env(run.env, run.env_kwargs()), cfg)
    keys = jnp.stack([jax.random.PRNGKey(run.seed)] * len(trials))
    alive = list(range(len(trials)))
    chunks = loop.num_chunks(trainer, run.total_steps)
    due = report_chunks(chunks, tuning.evaluations)
    reporter = (
        None
        if tuning.multi or not due
        else loop.evaluator(trainer, run.env, run.env_kwargs(), tuning.report_episodes)
    )

    def prune(update) -> None:
        if reporter is None or update.index not in due:
            return
        # every row, pruned ones included: one compiled shape for the whole trial
        returns = [m["return"] for m in reporter(update.state).metrics()]
        for i in list(alive):
            if _report(tuning, trials[i], update.env_steps, float(returns[i])):
                _finish(study, tuning, trials[i], None, pruned=True)
                alive.remove(i)

    result = loop.train(
        trainer,
        hyper,
        keys,
        chunks,
        progress_fn=prune,
        should_stop=lambda _: not alive,
        check=False,
    )
    if not alive:
        return
    # every surviving trial's evaluation episodes in one program too
    survivors = jax.tree.map(lambda x: x[np.asarray(alive)], result.state)
    scores = loop.evaluate(trainer, survivors, run.env, run.env_kwargs(), eval_episodes)
    for i, metrics in zip(alive, scores, strict=True):
        _finish(study, tuning, trials[i], metrics, pruned=False)


def report_chunks(chunks: int, evaluations: int) -> set[int]:
    """The chunks (1-based) after which a trial of ``chunks`` chunks reports its evaluation
    return: ``evaluations`` of them spread evenly, the last one before the final evaluation."""
    if evaluations < 1 or chunks < 2:
        return set()
    n = min(evaluations, chunks - 1)
    return {max(1, round(k * (chunks - 1) / n)) for k in range(1, n + 1)}


def worker(tuning: Tuning, eval_episodes: int, ask_lock=None) -> None:
    """Run trials until the study holds ``tuning.trials`` (finished, pruned or running), then
    wait while any of them runs (``heartbeats``): a dead worker's trial is failed and run again.

    ``ask_lock`` (shared by this machine's workers) serialises the count and ``study.ask``: on
    SQLite two processes can otherwise pop the same enqueued trial and both run it
    (optuna#4002). Workers elsewhere are kept to the total by ``_within_budget``.
    """
    study = tuning.open()
    lock = ask_lock or contextlib.nullcontext()
    eta = _Eta(tuning.trials, _started(study))
    while True:
        with lock:
            fail_stale(study, tuning.heartbeat)
            if (left := tuning.trials - _started(study)) <= 0:
                if not [t for t in _running(study) if "worker" in t.user_attrs]:
                    return
                trials = []  # wait: a running trial's worker may die (then it is run again)
            else:
                count = 1 if tuning.is_sb3() else min(tuning.batch, left)
                with warnings.catch_warnings():  # ``heartbeats`` beats, not Study.optimize
                    warnings.filterwarnings("ignore", "Heartbeat of storage", UserWarning)
                    trials = [study.ask() for _ in range(count)]
        if not trials:
            time.sleep(min(tuning.heartbeat, WAIT_S))
            continue
        if not (trials := _within_budget(study, tuning, trials)):
            return
        with heartbeats(study, trials, tuning.heartbeat):
            if tuning.is_sb3():
                sb3_trial(study, tuning, trials[0], eval_episodes)
            else:
                jax_trials(study, tuning, trials, eval_episodes)
        eta.round_done(len(trials))


class _Eta:
    """Prints, once the first round of this session is done, how long the study's remaining
    trials should take at that round's pace (one worker's view: workers share the trials)."""

    def __init__(self, total: int, started: int):
        self.total, self.done, self.t0, self.printed = total, started, time.perf_counter(), False

    def round_done(self, trials: int) -> None:
        self.done += trials
        left = self.total - self.done
        if self.printed or left <= 0:
            return
        per_trial = (time.perf_counter() - self.t0) / trials
        self.printed = True
        print(
            f"ETA: {left} trials left, about {left * per_trial / 60:.1f} min at "
            f"{per_trial:.1f} s per trial (first round; later ones may be pruned early)",
            flush=True,
        )


def _running(study) -> list:
    from optuna.trial import TrialState

    return study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))


@contextlib.contextmanager
def heartbeats(study, trials: list, interval: int):
    """While the body runs ``trials``, record their heartbeats every ``interval`` seconds (a
    thread; the first at once) and name this worker in their ``worker`` user attribute."""
    worker_id = f"{socket.gethostname()} pid {os.getpid()}"
    storage, stop = study._storage, threading.Event()
    for trial in trials:  # a heartbeat first: a trial that names its worker always has one
        storage.record_heartbeat(trial._trial_id)
        trial.set_user_attr("worker", worker_id)

    def beat() -> None:
        while not stop.wait(interval):
            for trial in trials:
                try:
                    storage.record_heartbeat(trial._trial_id)
                except Exception:  # noqa: BLE001 - a locked database: the next beat retries
                    pass  # (a trial counts as dead only after GRACE missed beats)

    thread = threading.Thread(target=beat, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


def fail_stale(study, interval: int, silent: bool = False) -> list[int]:
    """Fail the running trials whose heartbeat is ``GRACE`` intervals old (their worker died)
    and queue each again (the storage's retry callback); with ``silent`` also those with no
    heartbeat at all that started as long ago (left by a session that recorded none). A live
    worker's trials are never touched. Returns the numbers of the trials failed."""
    import optuna
    from optuna.trial import TrialState

    def failed() -> set[int]:
        return {t.number for t in study.get_trials(deepcopy=False, states=(TrialState.FAIL,))}

    before = failed()
    with warnings.catch_warnings():  # "experimental" in Optuna
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)
    if silent:
        cutoff = datetime.now() - timedelta(seconds=GRACE * interval)
        callback = study._storage.get_heartbeat_stale_trial_callback()
        for t in _running(study):
            if "worker" in t.user_attrs or (t.datetime_start or datetime.now()) > cutoff:
                continue
            with contextlib.suppress(optuna.exceptions.UpdateFinishedTrialError):
                if study._storage.set_trial_state_values(t._trial_id, TrialState.FAIL):
                    callback(study, study._storage.get_trial(t._trial_id))
    return sorted(failed() - before)


def _within_budget(study, tuning: Tuning, trials: list) -> list:
    """The asked ``trials`` among the study's first ``tuning.trials`` started ones.

    Workers on other machines (no shared lock) can ask for the last places at the same
    moment; the database numbers trials in order under a row lock, so the later ones are the
    surplus: they end as failed trials with the user attribute ``surplus`` and are not run.
    """
    from optuna.trial import TrialState

    states = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING)
    numbers = sorted(t.number for t in study.get_trials(deepcopy=False, states=states))
    places = set(numbers[: tuning.trials])
    for trial in trials:
        if trial.number not in places:
            trial.set_user_attr("surplus", True)
            study.tell(trial, state=TrialState.FAIL)
    return [t for t in trials if t.number in places]


def run_workers(tuning: Tuning, workers: int, eval_episodes: int) -> None:
    """``worker`` in this process, or in ``workers`` spawned processes sharing an ask lock."""
    if workers <= 1:
        worker(tuning, eval_episodes)
        return
    ctx = get_context("spawn")
    ask_lock = ctx.Lock()
    procs = [
        ctx.Process(target=worker, args=(tuning, eval_episodes, ask_lock)) for _ in range(workers)
    ]
    for p in procs:
        p.start()
    for p in procs:
        p.join()
    codes = [p.exitcode for p in procs]
    if any(code and code > 0 for code in codes) or all(codes):
        raise RuntimeError(f"a tuning worker failed (exit codes {codes})")
    if any(codes):  # killed by a signal: the others ran its trial again
        killed = [f"pid {p.pid} (signal {-p.exitcode})" for p in procs if p.exitcode]
        print(f"note: worker {', '.join(killed)} was killed; its trial was run again")


def _parse_enqueue(item: str) -> dict:
    return parse_set([kv for kv in item.split(",") if kv])


def provenance(study, tuning: Tuning, best) -> dict:
    """Where a best-parameters file came from: study, trials, best value, date and device."""
    states = [t.state.name for t in study.get_trials(deepcopy=False)]
    return {
        "study": tuning.study,
        "storage": tuning.storage,
        "algo": tuning.algo,
        "env": tuning.env,
        "obs": tuning.obs,
        "trials": len(states),
        "complete": states.count("COMPLETE"),
        "pruned": states.count("PRUNED"),
        "best_trial": best.number,
        "best_value": best.values if tuning.multi else best.value,
        "objective": "return, SR@20" if tuning.multi else "mean -d^2 evaluation return",
        "date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "device": _device(tuning),
    }


def _device(tuning: Tuning) -> str:
    if tuning.is_sb3():
        return "cpu (SB3, torch)"
    import jax

    return ", ".join(sorted({d.device_kind for d in jax.devices()}))


def write_best(study, tuning: Tuning, path: Path) -> Path:
    """The best trial's values (with the tuned env's obs layout) as an RL-Zoo-style YAML whose
    header comments record the provenance (``provenance``)."""
    from mjx_reach.invocation import command

    best = max(study.best_trials, key=lambda t: t.values[0]) if tuning.multi else study.best_trial
    params = {k: list(v) if isinstance(v, tuple) else v for k, v in best.params.items()}
    lines = ["Tuned by `mjx-reach tune`."]
    lines += [f"{k}: {v}" for k, v in provenance(study, tuning, best).items()]
    use = command("train", "--algo", tuning.algo, "--env", tuning.env, "--hparams", path)
    lines.append(f"Use: {use}")
    header = "".join(f"# {line}\n" for line in lines)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header + yaml.safe_dump({tuning.env: {"obs": tuning.obs, **params}}))
    return path


def open_study(tuning: Tuning, directions: list[str]):
    """Create or load the study and write to it once: a database that cannot be read or
    written (read-only, locked by another program, not a database) is refused in one line."""
    import optuna
    from sqlalchemy.exc import SQLAlchemyError

    try:
        study = optuna.create_study(
            study_name=tuning.study,
            storage=tuning.rdb(),
            directions=directions,
            load_if_exists=True,
        )
        study.set_user_attr("last_session", time.strftime("%Y-%m-%d %H:%M:%S"))
    except (SQLAlchemyError, optuna.exceptions.StorageInternalError) as exc:
        cause = exc.__cause__ if isinstance(exc.__cause__, SQLAlchemyError) else exc
        reason = (str(cause).strip().splitlines() or [type(cause).__name__])[0][:200]
        raise ConfigError(
            f"--storage {tuning.storage!r}: cannot open the study database for writing "
            f"({reason}): make it writable, wait for the program that locks it, or choose "
            "another --storage"
        ) from None
    return study


def tune(
    *,
    algo: str = "ppo",
    env: str = "WidowxReach-Fixed-v0",
    obs: str | None = None,
    trials: int = 100,
    steps: int | None = None,
    study: str | None = None,
    storage: str | None = None,
    workers: int = 1,
    batch: int = 1,
    objective: str = "return",
    search: Path | None = None,
    hparams: Path | None = None,
    sets: Sequence[str] = (),
    startup_trials: int | None = None,
    warmup_chunks: int = 1,
    eval_episodes: int = 100,
    evaluations: int = 5,
    report_episodes: int = 10,
    seed: int = 0,
    out: Path | None = None,
    fail_silent: bool = False,
    heartbeat: int = HEARTBEAT_S,
    enqueue: Sequence[str] = (),
) -> Path:
    """``mjx-reach tune``: create or resume the study, run ``workers`` worker processes until it
    holds ``trials`` finished trials, write the best values as a hyperparameter YAML (``out``,
    default ``runs/tune/<study>/best.yaml``) and return its path. ``sets`` and ``enqueue`` are
    ``KEY=VALUE`` strings (``enqueue``: comma-separated, one trial each); ``fail_silent`` also
    fails running trials that never sent a heartbeat (sessions without heartbeats)."""
    import optuna

    entry = algos.get(algo)
    user = load_yaml(hparams) if hparams else {}
    obs = obs or sections(user, env, "paper").get("obs") or bundled_obs(algo, env)
    short = env.removeprefix("WidowxReach-").removesuffix("-v0").lower()
    name = f"{algo}_{short}_{obs}" if study is None else check_name(study, "--study")
    given = {
        "trials": trials,
        "workers": workers,
        "batch": batch,
        "steps": steps,
        "eval_episodes": eval_episodes,
        "report_episodes": report_episodes,
        "heartbeat": heartbeat,
    }
    offsets = {
        "startup_trials": startup_trials,
        "warmup_chunks": warmup_chunks,
        "seed": seed,
        "evaluations": evaluations,
    }
    checks = {**dict.fromkeys(given, at_least(1)), **dict.fromkeys(offsets, at_least(0))}
    check_flags({**given, **offsets}, checks)
    if batch > MAX_BATCH:
        raise ConfigError(
            f"--batch {batch}: at most {MAX_BATCH} trials per round, so TPE sees the "
            f"results of one round before it samples the next; use --batch {MAX_BATCH}"
        )
    default_storage = f"sqlite:///{Path('runs') / 'tune' / name}.db"
    storage = default_storage if storage is None else check_storage(storage)
    if storage.startswith("sqlite:///"):
        Path(storage.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
    where = str(hparams)
    fixed = [(where, sections(user, env, obs, where)), ("--set", parse_set(list(sets)))]
    if steps is not None:
        fixed.append(("--steps", {"total_steps": steps}))
    space = load_space(search or entry.search_space, env, obs)
    tuning = Tuning(
        algo,
        env,
        obs,
        name,
        storage,
        trials,
        batch,
        objective == "multi",
        space,
        fixed,
        batch if startup_trials is None else startup_trials,
        warmup_chunks,
        seed,
        evaluations,
        report_episodes,
        heartbeat=heartbeat,
    )
    tuning.resolve({})  # fail early on bad keys
    directions = ["maximize", "maximize"] if tuning.multi else ["maximize"]
    opened = open_study(tuning, directions)
    if stale := fail_stale(opened, tuning.heartbeat, silent=fail_silent):
        print(f"note: trial(s) {stale} of {name} had no live worker: failed, to be run again")
    if running := _running(opened):
        print(
            f"note: {len(running)} trial(s) of {name} are running (other workers; a killed "
            f"one's trial is run again after {GRACE * tuning.heartbeat} s without heartbeat)"
        )
    for item in enqueue:
        opened.enqueue_trial(_parse_enqueue(item))
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    t0 = time.perf_counter()
    try:
        run_workers(tuning, workers, eval_episodes)
    except KeyboardInterrupt:
        from train.runner import Interrupted

        raise Interrupted(
            f"interrupted; finished trials are saved in {storage}: the same command continues "
            "the study (the trials it stopped are failed and run again once their heartbeats "
            f"are {GRACE} beats old)"
        ) from None
    opened = tuning.open()
    trials = opened.get_trials(deepcopy=False)
    # surplus asks (``_within_budget``) are failed unrun: not trials of the study's budget
    surplus = sum(bool(t.user_attrs.get("surplus")) for t in trials)
    states = [t.state.name for t in trials if not t.user_attrs.get("surplus")]
    wall = time.perf_counter() - t0
    print(
        f"study {name} ({storage}): {len(states)} trials, {states.count('COMPLETE')} complete, "
        f"{states.count('PRUNED')} pruned; {wall:.1f} s this session"
        + (f"; {surplus} surplus ask(s) of racing workers failed unrun" if surplus else "")
    )
    if not states.count("COMPLETE"):
        raise ConfigError(
            f"study {name} has no complete trial yet, so no best-parameters file: run it "
            "again with a larger --trials (or a later --startup-trials)"
        )
    return write_best(opened, tuning, out or Path("runs") / "tune" / name / "best.yaml")
