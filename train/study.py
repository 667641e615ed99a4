"""The study's protocol end to end (``mjx-reach study``): tune, train, evaluate, report.

Eighteen cells, each one algorithm of the study on Env1 or Env2. A cell's settings come from its
pinned file ``train/study_cells/<algo>_<env>.yaml`` and nothing else (not ``train/hparams``): the
study's sizes (8 envs for A2C/ACKTR/PPO, one for the others), its observation (``paper``; the HER
agents ``dict``), its −d² reward, 100-step episodes, and every algorithm field. Per cell:

* ``tune``: Optuna TPE (``constant_liar``) + median pruner, ``tune_trials`` × ``tune_steps``,
  in rounds of at most 10 trials trained in one compiled program; the pruner sees the
  evaluation return reported during each trial; objective: the mean −d² evaluation return
  (``train.tune``). Search ranges: ``train/search/<algo>.yaml`` (RL-Zoo's).
* ``train``: the tuned values on the pinned settings, ``seeds`` seeds in one program, resuming
  a checkpointed run (``train.runner``).
* ``eval``: ``episodes`` episodes per seed on MJX from the final training state, deterministic
  and stochastic (the study's rule: on-policy agents stochastic, off-policy deterministic; the
  other mode reported beside it), the random policy on the same goals.

Raw outputs of a finished cell land in ``<out>/<cell>/`` (``config.json``, ``tune.json``,
``trials.csv``, ``eval.json``, ``curves.csv``, ``best_policy.npz``, ``phases.jsonl``); a cell
whose ``eval.json`` exists is skipped, and a cell whose ``tune.json`` exists trains without
tuning again, so a study restarted on another machine resumes from what is committed.
``eval.study_report`` writes the page from those files alone (``--report-only``).

The page has several **families** of rows (``FAMILIES``, ``--families``): ``study`` (the
protocol above), ``mjx`` (the same 18 cells with the bundled settings as ``mjx-reach train``
resolves them, no tuning, 1,000 evaluation episodes per seed, raw files in ``<out>/mjx/``) and
``sb3`` (Stable-Baselines3 on the study cells' settings and tuned values, ``train.study_sb3``,
raw files in ``<out>/sb3/``). One loop (``run_study``: skip, commit, page) serves every family;
a ``Family`` says what differs (its docstring: the interface a new family implements).
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path

from eval.study import ENV1, ENV2, covered_s
from train import algos
from train.config import (
    ConfigError,
    RunConfig,
    apply,
    bundled_hparams,
    load_yaml,
    plain,
    sections,
    validate,
)
from train.platform import cpu_settings, usable_cores

ENVS = {"env1": ENV1, "env2": ENV2}
ALGOS = ("a2c", "acktr", "ddpg", "ppo", "sac", "td3", "trpo", "sac_her", "td3_her")
"""The study's algorithms, in its row order."""
ON_POLICY = ("a2c", "acktr", "ppo", "trpo")
"""Evaluated stochastically, as the study's scripts did; the others deterministically."""
CELLS_DIR = Path(__file__).with_name("study_cells")
FULL_RESULTS = Path("docs/results")
"""Where the full-scale study writes by default."""
REDUCED_RESULTS = Path("runs/study/results")
"""Where ``--tiny`` and reduced scales write unless ``--out`` says otherwise."""


@dataclasses.dataclass(frozen=True)
class Scale:
    """How big the study is: seeds, steps, evaluation episodes and the Optuna budget."""

    seeds: int = 10
    steps: int | None = 200_000  # None: each cell's own budget (its settings' total_steps)
    episodes: int = 100
    tune_trials: int = 100
    tune_steps: int = 10_000
    tune_batch: int = 10
    evaluations: int = 5  # evaluation returns reported to the pruner during a trial
    report_episodes: int = 10  # episodes of each reported evaluation


FULL = Scale()
"""The study's protocol."""
MJX_FULL = Scale(steps=None, episodes=1000)
"""The ``mjx`` family: 10 seeds at the bundled step budget, 1,000 evaluation episodes per seed
(issue 32: the precision target is measured on 1,000)."""
TINY = Scale(
    seeds=2,
    steps=1,
    episodes=5,
    tune_trials=2,
    tune_steps=1,
    tune_batch=2,
    evaluations=1,
    report_episodes=2,
)
"""``--tiny``: one chunk per run and per trial, with ``TINY_SIZES``: the pipeline end to end."""
TINY_SIZES = dict(
    rollout_len=8,
    updates_per_chunk=2,
    minibatches=2,
    vf_minibatches=2,
    epochs=1,
    inverse_every=1,
    hidden=(16, 16),
    iterations_per_chunk=16,
    batch_size=16,
    learning_starts=8,
    buffer_size=512,
)
"""Tiny sizes, each applied where the cell's config has the field (recorded in config.json)."""


@dataclasses.dataclass(frozen=True)
class Cell:
    """One algorithm of the study on one env."""

    algo: str
    env_short: str

    @property
    def env(self) -> str:
        return ENVS[self.env_short]

    @property
    def name(self) -> str:
        return f"{self.algo}_{self.env_short}"

    @property
    def settings_path(self) -> Path:
        return CELLS_DIR / f"{self.name}.yaml"

    @property
    def on_policy(self) -> bool:
        return self.algo in ON_POLICY


def all_cells(chosen_algos=None, chosen_envs=None) -> list[Cell]:
    """The cells to run, on-policy ones first (minutes each), in the study's row order."""
    for name in chosen_algos or ():
        if name not in ALGOS:
            raise ConfigError(f"unknown study algorithm {name!r}; the study's: {', '.join(ALGOS)}")
    picked = [a for a in ALGOS if not chosen_algos or a in chosen_algos]
    envs = [e for e in ENVS if not chosen_envs or e in chosen_envs]
    order = sorted(picked, key=lambda a: a not in ON_POLICY)
    return [Cell(a, e) for a in order for e in envs]


def load_settings(cell: Cell) -> dict:
    """The cell's pinned settings: algo, env, obs, env_options and every algorithm field."""
    data = load_yaml(cell.settings_path)
    if data.get("algo") != cell.algo or data.get("env") != cell.env:
        raise ConfigError(f"{cell.settings_path} is not the {cell.name} cell (algo/env differ)")
    return data


def resolve_cell(cell: Cell, tuned: dict, run_values: dict, sizes: dict | None = None):
    """``(run, algo_cfg)`` of a cell from its pinned file, ``tuned`` values and ``sizes``
    (``--tiny``) only: neither the bundled ``train/hparams`` nor the platform take part."""
    settings = load_settings(cell)
    where = str(cell.settings_path)
    run = RunConfig(algo=cell.algo, env=cell.env, platform="cpu")
    run = dataclasses.replace(run, obs=settings["obs"], env_options=dict(settings["env_options"]))
    run = apply(run, run_values, "the study's run settings")
    from train.runner import config_class

    cfg = apply(config_class(cell.algo)(), settings["algo_config"], where)
    cfg = apply(cfg, tuned, "the tuned values")
    return _checked(run, _with_sizes(cfg, sizes), cell)


def _with_sizes(cfg, sizes: dict | None):
    """``cfg`` with the ``--tiny`` sizes it has fields for."""
    if not sizes:
        return cfg
    names = {f.name for f in dataclasses.fields(cfg)}
    return apply(cfg, {k: v for k, v in sizes.items() if k in names}, "--tiny")


def _checked(run, cfg, cell: Cell):
    validate(run, {}, "run config")
    validate(cfg, {}, f"{cell.algo} config")
    return run, cfg


def resolve_bundled(cell: Cell, run_values: dict, sizes: dict | None = None):
    """``(run, algo_cfg)`` of an ``mjx`` cell: what ``mjx-reach train --algo A --env E``
    resolves (``train.runner.resolve_run``: the bundled ``train/hparams`` with its default
    observation, the CPU profile on a CPU), then the study's run values and ``sizes``; a
    ``total_steps`` of None keeps the bundled budget."""
    from train.runner import resolve_run

    values = dict(run_values)
    given = {key: values.pop(key, None) for key in ("seeds", "seed", "run", "runs_dir")}
    steps = values.pop("total_steps", None)
    run, cfg = resolve_run(algo=cell.algo, env=cell.env, steps=steps, **given)
    run = apply(run, values, "the study's run settings")
    return _checked(run, _with_sizes(cfg, sizes), cell)


def hparams_notes(path: Path, env: str, obs: str) -> list[str]:
    """The comments of a bundled hyperparameter file that say what its values were measured
    against: its header and the block above the ``env`` (and ``env/obs``) section, each one
    paragraph."""
    lines = path.read_text().splitlines() if path.is_file() else []

    def paragraph(block: list[str]) -> str:
        return " ".join(line.lstrip("#").strip() for line in block)

    header = []
    for line in lines:
        if not line.startswith("#"):
            break
        header.append(line)
    notes = [paragraph(header)] if header else []
    for i, line in enumerate(lines):
        if line.split(":", 1)[0] in (env, f"{env}/{obs}") and not line.startswith("#"):
            start = i
            while start > 0 and lines[start - 1].startswith("#"):
                start -= 1
            block = lines[start:i]
            if block and block != header:
                notes.append(paragraph(block))
    return notes


@dataclasses.dataclass(frozen=True)
class Family:
    """One family of rows on the study page. A new family is a subclass (or instance) with
    these, and one entry in ``FAMILIES``:

    * ``name`` (``--families``), ``subdir`` (its raw files in ``<out>/<subdir>/<cell>/``, its
      runs in ``<work>/<subdir>/<cell>``; ``""`` for the study's own), ``tunes`` (Optuna first,
      the best values then trained), ``full`` and ``tiny`` (its ``Scale`` at full size and
      with ``--tiny``);
    * ``cells(algo_names, env_names)``: its cells for ``--algos``/``--envs``, and
      ``selector(cell)``: the names that pick one cell alone;
    * ``resolve(cell, tuned, run_values, sizes)``: the ``(run, algo_cfg)`` a cell trains
      (``run_values``: seeds, steps, run name and directory, evaluation and checkpoints);
    * ``settings(cell, run)``: what ``config.json`` records of where the settings came from;
    * ``modes(cell)``: the evaluation modes besides the random policy, the primary one first;
    * ``evaluate(cell, run_dir, run, cfg, episodes)``: ``eval.json``'s per-mode, per-seed
      metrics (``evaluate_cell`` from the JAX run's last checkpoint unless overridden);
    * ``run(study, cell)``: the cell's phases not done yet, False once the time limit stops
      them (``run_cell`` unless overridden: a family with its own trainer, such as ``sb3``,
      overrides ``run`` and ``cells`` instead of the four above).
    """

    name: str
    subdir: str
    tunes: bool
    full: Scale
    tiny: Scale = TINY

    def cells(self, algo_names=None, env_names=None) -> list[Cell]:
        return all_cells(algo_names, env_names)

    def selector(self, cell: Cell) -> tuple[str, str]:
        """The ``--algos`` and ``--envs`` names that pick ``cell`` alone (``--jobs``)."""
        return cell.algo, cell.env_short

    def resolve(self, cell: Cell, tuned: dict, run_values: dict, sizes: dict | None = None):
        raise NotImplementedError

    def settings(self, cell: Cell, run) -> dict:
        raise NotImplementedError

    def modes(self, cell: Cell) -> tuple[str, ...]:
        raise NotImplementedError

    def evaluate(self, cell: Cell, run_dir: Path, run, cfg, episodes: int) -> dict:
        return evaluate_cell(run_dir, run, cfg, episodes, self.modes(cell))

    def run(self, study: Study, cell: Cell) -> bool:
        return run_cell(study, cell)

    def scale(self, *, tiny=False, seeds=None, steps=None, trials=None, episodes=None):
        """The scale asked for (``tiny`` or ``full`` with the given sizes on top), and whether
        it is this family's full one; a family that does not tune ignores ``trials``."""
        base = self.tiny if tiny else self.full
        given = {"seeds": seeds, "steps": steps, "tune_trials": trials, "episodes": episodes}
        for key, value in given.items():
            if value is not None and value < 1:
                raise ConfigError(f"--{key.removeprefix('tune_').replace('_', '-')} must be ≥ 1")
        if not self.tunes:
            given["tune_trials"] = None
        scale = dataclasses.replace(base, **{k: v for k, v in given.items() if v is not None})
        return scale, scale == self.full


@dataclasses.dataclass(frozen=True)
class StudyFamily(Family):
    """The study's protocol: pinned cells, tuned, evaluated by the study's rule."""

    def resolve(self, cell, tuned, run_values, sizes=None):
        return resolve_cell(cell, tuned, run_values, sizes)

    def settings(self, cell, run) -> dict:
        return {
            "settings_file": f"train/study_cells/{cell.settings_path.name}",
            "settings": load_settings(cell),
        }

    def modes(self, cell) -> tuple[str, ...]:
        if cell.on_policy:
            return ("stochastic", "deterministic")
        return ("deterministic", "stochastic")


@dataclasses.dataclass(frozen=True)
class BundledFamily(Family):
    """mjx-reach with its bundled settings (``resolve_bundled``), untuned; deterministic
    evaluation (the policy the robot runs), the on-policy agents stochastic as well."""

    def resolve(self, cell, tuned, run_values, sizes=None):
        return resolve_bundled(cell, run_values, sizes)

    def settings(self, cell, run) -> dict:
        path = bundled_hparams(cell.algo)
        where = f"train/hparams/{path.name}"
        data = load_yaml(path) if path.is_file() else {}
        profile = cpu_settings(cell.algo, cell.env) if run.platform == "cpu" else {}
        return {
            "settings_file": where,
            "settings": sections(data, cell.env, run.obs, where),
            "settings_notes": hparams_notes(path, cell.env, run.obs),
            "platform": run.platform,
            "cpu_profile": plain(profile),
        }

    def modes(self, cell) -> tuple[str, ...]:
        return ("deterministic", "stochastic") if cell.on_policy else ("deterministic",)


STUDY = StudyFamily("study", "", tunes=True, full=FULL)
MJX = BundledFamily("mjx", "mjx", tunes=False, full=MJX_FULL)
FAMILIES = {
    "study": "train.study:STUDY",
    "mjx": "train.study:MJX",
    "sb3": "train.study_sb3:SB3",
}
"""Every family of rows, in the order they run: name -> ``module:attribute`` of its ``Family``
(imported when asked for, so a family's module may import this one)."""


def families(names: Sequence[str] | None = None) -> list[Family]:
    """The families ``names`` asks for (default all), in ``FAMILIES`` order."""
    import importlib

    for name in names or ():
        if name not in FAMILIES:
            raise ConfigError(f"unknown study family {name!r}; the families: {', '.join(FAMILIES)}")
    out = []
    for name, where in FAMILIES.items():
        if not names or name in names:
            module, attr = where.split(":")
            out.append(getattr(importlib.import_module(module), attr))
    return out


@dataclasses.dataclass(frozen=True)
class CellResolver:
    """``train.tune``'s trial configs for a study cell (picklable)."""

    cell: Cell
    steps: int
    runs_dir: str
    sizes: tuple = ()

    def __call__(self, values: dict, run_name: str = ""):
        flags = {"seeds": 1, "seed": 0, "total_steps": self.steps, "runs_dir": self.runs_dir}
        flags["run"] = f"{self.cell.name}/{run_name}" if run_name else ""
        return resolve_cell(self.cell, values, flags, dict(self.sizes))


@dataclasses.dataclass
class Study:
    """One family of one invocation: its scale, where its runs and raw outputs go, and what it
    records."""

    scale: Scale
    work: Path  # the family's run directories and Optuna storages (not committed)
    out: Path  # the family's raw outputs per cell (under docs/results at full scale)
    command: str
    tiny: bool = False
    commit: bool = False
    time_limit: float | None = None
    t0: float = dataclasses.field(default_factory=time.perf_counter)
    code: str = dataclasses.field(default_factory=lambda: git_commit())  # at start: the code run
    family: Family = STUDY

    @property
    def sizes(self) -> dict:
        return TINY_SIZES if self.tiny else {}

    def seconds_left(self) -> float | None:
        """Seconds until the time limit (None without one)."""
        return (
            None if self.time_limit is None else self.time_limit - (time.perf_counter() - self.t0)
        )

    def time_left(self) -> bool:
        left = self.seconds_left()
        return left is None or left > 0


def device() -> str:
    """What the phases ran on: the JAX device and, on the CPU, the cores this process may use."""
    import jax

    kind = jax.devices()[0].device_kind
    if jax.devices()[0].platform == "cpu":
        return f"cpu ({usable_cores()} core(s) of {os.cpu_count()})"
    return kind


def git_commit() -> str:
    """The checkout's commit (``+dirty`` when tracked files outside the results differ), or what
    ``MJX_REACH_COMMIT`` names when set: a lent device's copy has either no ``.git`` or the one
    its session started from, whose HEAD is not the tree it was sent."""
    given = os.environ.get("MJX_REACH_COMMIT")
    if given:
        return f"{given} (MJX_REACH_COMMIT)"
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", ".", ":!docs/results*"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout; set MJX_REACH_COMMIT)"
    return head + ("+dirty" if dirty else "")


def machine() -> dict:
    """What ran a cell: the CPU model, its cores and the JAX device (``config.json``)."""
    import platform

    model = platform.processor() or platform.machine()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        names = [x for x in cpuinfo.read_text().splitlines() if x.startswith("model name")]
        model = names[0].split(":", 1)[1].strip() if names else model
    return {"cpu": model, "cores": os.cpu_count(), "device": device()}


def log_phase(out: Path, cell: Cell, phase: str, seconds: float, **extra) -> None:
    row = {
        "cell": cell.name,
        "phase": phase,
        "seconds": round(seconds, 1),
        "device": device(),
        "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        **extra,
    }
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "phases.jsonl", "a") as f:
        f.write(json.dumps(row) + "\n")
    print(f"{cell.name}: {phase} {seconds:.1f} s", flush=True)


def tune_cell(study: Study, cell: Cell) -> dict:
    """The cell's Optuna study (resumed from its storage), its provenance in ``tune.json`` and
    every trial in ``trials.csv``."""
    import optuna

    from train import tune

    scale = study.scale
    tune_dir = study.work / "tune" / cell.name
    tune_dir.mkdir(parents=True, exist_ok=True)
    storage = f"sqlite:///{tune_dir / 'optuna.db'}"
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    opt = optuna.create_study(
        study_name=cell.name, storage=storage, direction="maximize", load_if_exists=True
    )
    search = algos.get(cell.algo).search_space
    settings = load_settings(cell)
    resolver = CellResolver(
        cell, scale.tune_steps, str(tune_dir / "trials"), tuple(study.sizes.items())
    )
    tuning = tune.Tuning(
        algo=cell.algo,
        env=cell.env,
        obs=settings["obs"],
        study=cell.name,
        storage=storage,
        trials=scale.tune_trials,
        batch=scale.tune_batch,
        multi=False,
        space=tune.load_space(search, cell.env, settings["obs"]),
        fixed=[],
        startup_trials=scale.tune_batch,  # pruning from the second round on
        warmup_chunks=1,
        seed=0,
        evaluations=scale.evaluations,
        report_episodes=scale.report_episodes,
        resolver=resolver,
    )
    # trials a killed study left running (no live heartbeat): failed and queued again
    tune.fail_stale(tuning.open(), tuning.heartbeat, silent=True)
    t0 = time.perf_counter()
    tune.worker(tuning, scale.episodes)
    opt = tuning.open()
    trials = opt.get_trials(deepcopy=False)
    states = [t.state.name for t in trials]
    best = opt.best_trial
    prov = {
        "cell": cell.name,
        "sampler": "TPE (constant_liar, seed 0)",
        "pruner": f"median (from round 2: {scale.tune_batch} finished trials; "
        f"up to {scale.evaluations} evaluations of {scale.report_episodes} deterministic "
        "episodes reported per trial, spread over its chunks before the last)",
        "objective": f"mean -d^2 return over {scale.episodes} deterministic evaluation episodes",
        "search_space": tuning.space,
        "trials": len(trials),
        "complete": states.count("COMPLETE"),
        "pruned": states.count("PRUNED"),
        "failed": states.count("FAIL"),
        "steps_per_trial": scale.tune_steps,
        "round": scale.tune_batch,
        "best_trial": best.number,
        "best_value": best.value,
        "best_params": _best_values(best, tuning),
        "device": device(),
        "wall_s": round(trials_busy_s(trials), 1),  # every session's, a resumed tuning's too
        "process_s": round(time.perf_counter() - t0, 1),
    }
    cell_out = study.out / cell.name
    cell_out.mkdir(parents=True, exist_ok=True)
    (cell_out / "tune.json").write_text(json.dumps(prov, indent=2) + "\n")
    with open(cell_out / "trials.csv", "w", newline="") as f:
        names = sorted({k for t in trials for k in t.params})
        writer = csv.writer(f)
        writer.writerow(["number", "state", "value", *names])
        for t in trials:
            writer.writerow([t.number, t.state.name, t.value, *(t.params.get(k) for k in names)])
    return prov


def trials_busy_s(trials) -> float:
    """Seconds in which at least one of ``trials`` ran (the union of their start-to-end spans):
    a tuning's wall time summed over every process and session that ran it, idle gaps left out.
    Failed trials are left out: one a killed process left running ends when the next session
    fails it as stale, its span covering the gap (its round's other trials ran again)."""
    return covered_s(
        (t.datetime_start.timestamp(), t.datetime_complete.timestamp())
        for t in trials
        if t.datetime_start is not None
        and t.datetime_complete is not None
        and getattr(t.state, "name", "") != "FAIL"
    )


def _best_values(best, tuning) -> dict:
    """The best trial's config values (``same_as`` entries filled in)."""
    out = dict(best.params)
    for name, spec in tuning.space.items():
        if "same_as" in spec:
            out[name] = out[spec["same_as"]]
    return out


def train_cell(study: Study, cell: Cell, tuned: dict):
    """The cell's seeds trained in one program (a checkpointed, unfinished run resumes; a
    finished one whose checkpoints are gone trains again). A run left in the work directory
    by other settings (a bundled edit since, other tuned values) is
    never reused: it would be committed under today's settings."""
    from train.runner import has_checkpoint, load_config, train

    run_dir = study.work / cell.name
    flags = {
        "seeds": study.scale.seeds,
        "seed": 0,
        "total_steps": study.scale.steps,
        "run": cell.name,
        "runs_dir": str(study.work),
        "eval_episodes": study.scale.episodes,
        "checkpoint_every": 10,
        "checkpoint_interval_s": 60.0,
    }
    run, cfg = study.family.resolve(cell, tuned, flags, study.sizes)
    if has_checkpoint(run_dir) and (run_dir / "config.yaml").is_file():
        run, cfg = _check_same_training(run_dir, load_config(run_dir), (run, cfg))
        if not (run_dir / "summary.json").is_file():
            train(run, cfg, resume=True, quiet=True)
    else:  # cut off before its first checkpoint, or copied without its checkpoints (the
        # evaluation restores the final state): trained again, under the run's lock
        if (run_dir / "summary.json").is_file():
            print(f"{cell.name}: {run_dir} has no checkpoint left; training it again", flush=True)
        train(run, cfg, overwrite=run_dir.exists(), quiet=True)
    return run, cfg.with_budget(run.total_steps)  # what trained (and is recorded), resumed or not


TRAINING_FIELDS = ("algo", "env", "obs", "env_options", "seeds", "seed", "total_steps")
"""The run settings a trained run's numbers depend on (not where it lives, how often it
checkpoints or how many episodes its own summary evaluated)."""


def _check_same_training(run_dir: Path, found, wanted):
    """``found``, the run in ``run_dir``, when it trains as the cell's settings now say (each
    algo config compared at its run's budget); else a ConfigError naming the fields."""
    from train.config import plain

    def flat(run, cfg) -> dict:
        settings = plain(run.to_dict())
        algo = plain(cfg.with_budget(run.total_steps).to_dict())
        return {**{f"run.{k}": settings[k] for k in TRAINING_FIELDS}, **algo}

    have, want = flat(*found), flat(*wanted)
    differ = sorted(k for k in have.keys() | want.keys() if have.get(k) != want.get(k))
    if differ:
        shown = ", ".join(f"{k}: {have.get(k)!r} there, {want.get(k)!r} now" for k in differ[:6])
        raise ConfigError(
            f"{run_dir} was trained with other settings than {run_dir.name} has now ({shown}): "
            "remove that directory (or give another --work) to train the cell again"
        )
    return found


def final_state(run_dir: Path, run, cfg):
    """The trainer and the last checkpointed state of a finished run (every seed's row)."""
    import jax

    from train.checkpoint import Checkpointer
    from train.common import init_batch, make_env

    cfg = cfg.with_budget(run.total_steps)
    trainer = algos.get(run.algo).load()(make_env(run.env, run.env_kwargs()), cfg)
    keys = jax.numpy.stack([jax.random.PRNGKey(run.seed + i) for i in range(run.seeds)])
    hyper = jax.tree.map(lambda x: jax.numpy.broadcast_to(x, (run.seeds,)), cfg.hyper())
    like = jax.eval_shape(lambda k, h: init_batch(trainer, k, h), keys, hyper)
    ckpt = Checkpointer(run_dir / "checkpoints")
    try:
        _, state = ckpt.restore(like)
    finally:
        ckpt.close()
    return trainer, state, cfg


def sampling_act(trainer, cfg):
    """``act(params, obs, key)`` of a stochastic evaluation, ``params`` = (state, seed key):
    each trainer's ``sample_act`` (the on-policy agents' Gaussian clipped to [-1, 1], as the env
    clips; SAC's squashed Gaussian; TD3/DDPG's action plus their Gaussian exploration noise)."""
    import jax

    hyper = cfg.hyper()

    def act(params, obs, key):
        state, own = params
        return trainer.sample_act(state, obs, jax.random.fold_in(own, jax.random.bits(key)), hyper)

    return act


def evaluate_cell(
    run_dir: Path, run, cfg, episodes: int, modes=("deterministic", "stochastic")
) -> dict:
    """Every seed's metrics in ``modes`` and the random policy's, on the same goals (the study's
    −d², ``EVAL_SEED``), with the study's reach times beside ours."""
    import jax

    from eval.rollout import Evaluator, random_keys, study_env
    from eval.study import study_reach_times

    trainer, state, cfg = final_state(run_dir, run, cfg)
    env = study_env(run.env, run.env_kwargs())
    seeds = [run.seed + i for i in range(run.seeds)]
    rollouts = {}
    if "deterministic" in modes:
        rollouts["deterministic"] = Evaluator(env, trainer.act, episodes)(state)
    if "stochastic" in modes:
        own = jax.numpy.stack([jax.random.PRNGKey(1000 + s) for s in seeds])
        sampled = Evaluator(env, sampling_act(trainer, cfg), episodes, noisy=True)
        rollouts["stochastic"] = sampled((state, own))
    rollouts["random"] = Evaluator(env, None, episodes)(random_keys(seeds))
    out = {}
    for mode, r in rollouts.items():
        rows = {}
        for i, (metrics, seed) in enumerate(zip(r.metrics(), seeds, strict=True)):
            rows[str(seed)] = {**metrics, **study_reach_times(r.distances[i], r.lengths[i])}
        out[mode] = rows
    return out


def _copy_curves(run_dir: Path, dest: Path) -> None:
    """Every seed's ``curve.csv`` in one file with a leading ``seed`` column."""
    rows, header = [], None
    for path in sorted(run_dir.glob("seed_*/curve.csv"), key=lambda p: int(p.parent.name[5:])):
        seed = path.parent.name.removeprefix("seed_")
        with open(path, newline="") as f:
            reader = csv.reader(f)
            header = next(reader)
            rows += [[seed, *r] for r in reader]
    with open(dest, "w", newline="") as f:
        writer = csv.writer(f)
        if header:
            writer.writerow(["seed", *header])
        writer.writerows(rows)


def write_cell(study: Study, cell: Cell, run, cfg, evals: dict, tuned: dict) -> Path:
    """The cell's raw outputs (besides tune.json/trials.csv/phases.jsonl) under ``out``."""
    run_dir = study.work / cell.name
    dest = study.out / cell.name
    dest.mkdir(parents=True, exist_ok=True)
    summary = json.loads((run_dir / "summary.json").read_text())
    primary = study.family.modes(cell)[0]
    steps = summary["total_steps_per_seed"]
    config = {
        "cell": cell.name,
        "family": study.family.name,
        **study.family.settings(cell, run),
        "tuned": tuned,
        "tiny_sizes": study.sizes,
        "resolved": {"run": plain(run.to_dict()), "algo": plain(cfg.to_dict())},
        "scale": dataclasses.asdict(study.scale),
        "commit": study.code,
        "command": study.command,
        **launched_by(),
        "versions": json.loads((run_dir / "versions.json").read_text()),
        "machine": machine(),
    }
    (dest / "config.json").write_text(json.dumps(config, indent=2, default=str) + "\n")
    record = {
        "cell": cell.name,
        "algo": cell.algo,
        "env": cell.env,
        "obs": run.obs,
        "episodes": study.scale.episodes,
        "steps_per_seed": steps,
        "steps_asked": run.total_steps,
        "primary_mode": primary,
        "train_wall_s": summary["train_wall_s"],
        "compile_s": summary.get("compile_s"),
        "seeds": sorted(int(s) for s in evals["deterministic"]),
        # seed -> why: NaN/inf in training froze it at its last finite state, evaluated there
        "diverged": summary.get("diverged", {}),
        **evals,
    }
    (dest / "eval.json").write_text(json.dumps(record, indent=2, default=float) + "\n")
    _copy_curves(run_dir, dest / "curves.csv")
    best = max(evals[primary], key=lambda s: evals[primary][s]["return"])
    shutil.copyfile(run_dir / f"seed_{best}" / "policy.npz", dest / "best_policy.npz")
    return dest


def run_cell(study: Study, cell: Cell) -> bool:
    """The phases of one cell that are not done yet; False once the time limit stops it."""
    dest = study.out / cell.name
    if (dest / "eval.json").is_file():
        print(f"{cell.name}: done ({dest / 'eval.json'})", flush=True)
        return True
    tuned = {}
    if study.family.tunes:
        if not (dest / "tune.json").is_file():
            if not study.time_left():
                return False
            prov = tune_cell(study, cell)
            log_phase(dest, cell, "tune", prov["wall_s"], trials=prov["trials"])
        tuned = json.loads((dest / "tune.json").read_text())["best_params"]
    if not study.time_left():
        return False
    t0 = time.perf_counter()
    run, cfg = train_cell(study, cell, tuned)
    log_phase(dest, cell, "train", time.perf_counter() - t0)
    t0 = time.perf_counter()
    evals = study.family.evaluate(cell, study.work / cell.name, run, cfg, study.scale.episodes)
    write_cell(study, cell, run, cfg, evals, tuned)
    log_phase(dest, cell, "eval", time.perf_counter() - t0)
    return True


def commit_cell(study: Study, cell: Cell, pages: Sequence[Path]) -> None:
    """``git add`` the cell's raw outputs and the pages and commit them (``--commit``); a busy
    index (another git command at the same moment) is retried, a failure only warned about:
    the files stay on disk and the next cell's commit takes them."""
    dest = study.out / cell.name
    paths = [str(dest), *map(str, pages)]
    family = "" if study.family is STUDY else f" {study.family.name}"
    seeds = len(json.loads((dest / "eval.json").read_text())["seeds"])
    phases = [json.loads(line) for line in (dest / "phases.jsonl").read_text().splitlines()]
    where = next((p["device"] for p in phases if p["phase"] == "train"), device())
    message = f"study{family}: {cell.name} at {seeds} seeds ({where})"
    for attempt in range(5):
        add = subprocess.run(["git", "add", "--", *paths], capture_output=True, text=True)
        done = add.returncode == 0 and (
            subprocess.run(
                ["git", "commit", "-q", "-m", message, "--", *paths],
                capture_output=True,
                text=True,
            ).returncode
            == 0
        )
        if done:
            print(f"{cell.name}: committed", flush=True)
            return
        time.sleep(5.0 * (attempt + 1))
    print(f"warning: could not commit {cell.name}'s outputs; they are in {paths[0]}", flush=True)


def output_dir(out: Path | None, full: bool, tiny: bool = False) -> Path:
    """``out``, else ``docs/results`` for the full protocol and ``runs/study/results`` for
    ``tiny`` or any reduced setting: only an explicit ``out`` writes reduced numbers into
    tracked files."""
    if out is not None:
        return out
    return FULL_RESULTS if full and not tiny else REDUCED_RESULTS


WORK = Path("runs/study")
"""Where the study's run directories go by default (``--work``)."""


README = Path("README.md")
"""Its agents table is rewritten from ``docs/results/mjx`` with the committed page."""


@dataclasses.dataclass(frozen=True)
class StudyRequest:
    """What one ``mjx-reach study`` invocation asks for: the families (``family_names``) and
    cells (``algo_names`` x ``env_names``; default all), sizes over each family's scale, where
    results and runs go."""

    algo_names: Sequence[str] | None = None
    env_names: Sequence[str] | None = None
    seeds: int | None = None
    steps: int | None = None
    trials: int | None = None
    episodes: int | None = None
    out: Path | None = None
    time_limit: float | None = None
    work: Path = WORK
    tiny: bool = False
    commit: bool = False
    family_names: Sequence[str] | None = None
    jobs: int = 1
    pages: bool = True

    def command(self) -> str:
        """The ``mjx-reach study`` command line of this request (the page records it)."""
        parts = ["mjx-reach", "study"]
        named = (("algos", self.algo_names), ("envs", self.env_names))
        for flag, names in (*named, ("families", self.family_names)):
            if names:
                parts += [f"--{flag}", *names]
        sizes = {"seeds": self.seeds, "steps": self.steps, "trials": self.trials}
        sizes |= {"episodes": self.episodes, "out": self.out, "time_limit": self.time_limit}
        for flag, value in sizes.items():
            if value is not None:
                parts += [f"--{flag.replace('_', '-')}", str(value)]
        if self.work != WORK:
            parts += ["--work", str(self.work)]
        if self.jobs != 1:
            parts += ["--jobs", str(self.jobs)]
        flags = (("tiny", self.tiny), ("commit", self.commit), ("no-pages", not self.pages))
        parts += [f"--{flag}" for flag, on in flags if on]
        return shlex.join(parts)

    def one_cell(self, family: Family, cell: Cell, time_limit: float | None) -> StudyRequest:
        """The request a ``--jobs`` worker process runs: ``cell`` of ``family`` alone, with
        the same sizes and paths, no page and no commit (the parent writes and commits those
        one cell at a time, so no two processes write the page or the index at once)."""
        algo, env = family.selector(cell)
        return dataclasses.replace(
            self,
            algo_names=(algo,),
            env_names=(env,),
            family_names=(family.name,),
            time_limit=time_limit,
            commit=False,
            jobs=1,
            pages=False,
        )

    def scales(self) -> list[tuple[Family, Scale, bool]]:
        """Each family asked for, its scale and whether that is the family's full one."""
        sizes = {"seeds": self.seeds, "steps": self.steps, "trials": self.trials}
        sizes |= {"episodes": self.episodes, "tiny": self.tiny}
        return [(f, *f.scale(**sizes)) for f in families(self.family_names)]


def write_pages(results: Path, page: Path) -> list[Path]:
    """The study page from ``results``; where ``results`` is the committed ``docs/results``,
    also the README's agents table from its ``mjx`` cells. The files written."""
    from eval import readme_table
    from eval.study_report import study_report

    written = [study_report(results, page)]
    if results.resolve() == FULL_RESULTS.resolve() and README.is_file():
        if readme_table.update(README, results / MJX.subdir, f"{FULL_RESULTS}/{MJX.subdir}"):
            written.append(README)
    return written


def _cell_finished(study: Study, results: Path, page: Path, pages: bool, cell, done_before):
    """After a cell's phases: the page (unless ``pages`` is off) and, with ``--commit``, a
    commit of a cell that ran now."""
    written = write_pages(results, page) if pages else []
    if study.commit and not done_before and (study.out / cell.name / "eval.json").is_file():
        commit_cell(study, cell, written)


def _label(study: Study, cell: Cell) -> str:
    return f"{study.family.subdir}/{cell.name}" if study.family.subdir else cell.name


def _cells_here(study: Study, cells, failed: list, finished) -> bool:
    """Run ``cells`` one after another in this process; True once the time limit stops them.
    A failed cell is added to ``failed`` and the others go on."""
    from train.runner import NotFinite

    for cell in cells:
        done_before = (study.out / cell.name / "eval.json").is_file()
        try:
            if not study.family.run(study, cell):
                print(
                    f"time limit: stopping before {_label(study, cell)}; rerun to resume",
                    flush=True,
                )
                return True
        except (ConfigError, RuntimeError, ValueError, NotFinite) as exc:  # the others go on
            failed.append(_label(study, cell))
            print(f"{_label(study, cell)} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            continue
        finished(cell, done_before)
    return False


def core_shares(jobs: int) -> list[set[int]]:
    """One share of this process's cores per job (disjoint while there are enough; jobs
    beyond the core count share), so parallel cells do not contend for the same cores and
    each cell's phases record the cores it had. Empty sets (no pinning) without Linux's
    affinity mask and ``taskset``."""
    if not hasattr(os, "sched_getaffinity") or shutil.which("taskset") is None:
        return [set() for _ in range(jobs)]
    cores = sorted(os.sched_getaffinity(0))
    per = max(1, len(cores) // jobs)
    return [{cores[(i * per + k) % len(cores)] for k in range(per)} for i in range(jobs)]


def _relay(proc: subprocess.Popen, label: str) -> None:
    for line in proc.stdout:
        print(f"[{label}] {line}", end="", flush=True)


PARENT_COMMAND = "MJX_REACH_STUDY_COMMAND"
"""Set by ``--jobs`` for its cell processes: the command the user ran, which each cell's
``config.json`` records as ``launched_by`` beside its own ``command``."""


def launched_by() -> dict:
    """``{"launched_by": <the user's command>}`` in a ``--jobs`` cell process, else ``{}``."""
    return {"launched_by": parent} if (parent := os.environ.get(PARENT_COMMAND)) else {}


def _start_cell(request: StudyRequest, study: Study, cell, cores: set[int]):
    """A ``mjx-reach study`` process for ``cell`` alone (``StudyRequest.one_cell``) with the
    time left, pinned to ``cores`` (taskset, not a fork-time hook: JAX threads are running),
    and the thread that relays its output under the cell's name."""
    argv = shlex.split(request.one_cell(study.family, cell, study.seconds_left()).command())[1:]
    pin = ["taskset", "-c", ",".join(map(str, sorted(cores)))] if cores else []
    proc = subprocess.Popen(
        [*pin, sys.executable, "-m", "train.cli", *argv],
        env={**os.environ, PARENT_COMMAND: request.command()},
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    relay = threading.Thread(target=_relay, args=(proc, _label(study, cell)), daemon=True)
    relay.start()
    return proc, relay


def _cells_in_processes(request: StudyRequest, study: Study, cells, failed: list, finished):
    """Run ``cells`` ``request.jobs`` at a time, each in its own ``mjx-reach study`` process
    (``StudyRequest.one_cell``) pinned to its share of the cores, its output relayed with the
    cell's name in front; this process writes the page and commits after each one ends. True
    once the time limit stops the study (the running cells finish their phases first)."""
    pending = [c for c in cells if not (study.out / c.name / "eval.json").is_file()]
    shares, running, stopped, failed_here = core_shares(request.jobs), {}, False, set()
    try:
        while pending or running:
            while pending and len(running) < request.jobs and not stopped:
                if not study.time_left():
                    label = _label(study, pending[0])
                    print(f"time limit: stopping before {label}; rerun to resume", flush=True)
                    stopped = True
                    break
                cell = pending.pop(0)
                slot = next(i for i in range(request.jobs) if i not in running)
                proc, relay = _start_cell(request, study, cell, shares[slot])
                running[slot] = (proc, relay, cell)
            for slot, (proc, relay, cell) in list(running.items()):
                if proc.poll() is None:
                    continue
                relay.join()
                del running[slot]
                if (study.out / cell.name / "eval.json").is_file():
                    finished(cell, False)
                elif study.time_left():  # it stopped before its time was up: it failed
                    failed_here.add(cell.name)
                    print(f"{_label(study, cell)} failed (exit {proc.returncode})", file=sys.stderr)
                else:
                    stopped = True
            time.sleep(0.5)
    finally:  # Ctrl-C or a kill of this process: each cell process stops as its own Ctrl-C
        for proc, relay, cell in running.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
            proc.wait()
            relay.join()
            if (study.out / cell.name / "eval.json").is_file():  # it finished meanwhile
                finished(cell, False)
    failed.extend(_label(study, c) for c in cells if c.name in failed_here)  # the cells' order
    return stopped


def run_study(request: StudyRequest, report_only: bool = False) -> bool:
    """``mjx-reach study``: run the cells of ``request`` not done yet, family by family
    (``request.jobs`` cells at a time), and write the page beside the results; with
    ``report_only`` only the page. True when every cell ran; False when one failed (a bad
    setting, or training diverged: its last finite checkpoint kept) or the time limit stopped
    the study (rerun it to resume)."""
    r = request
    scales = r.scales()
    results = output_dir(r.out, all(full for _, _, full in scales), r.tiny)
    page = results.with_suffix(".md")
    if report_only:
        if not results.is_dir():
            raise ConfigError(f"--report-only: no results directory {results}; give --out")
        for path in write_pages(results, page):
            print(f"wrote {path}")
        return True
    if r.jobs < 1:
        raise ConfigError(f"--jobs must be ≥ 1 (cells run at once), not {r.jobs}")
    plan = [(f, scale, f.cells(r.algo_names, r.env_names)) for f, scale, _ in scales]
    if r.tiny:
        import jax

        jax.config.update("jax_platforms", "cpu")
    failed, stopped = [], False
    t0, code = time.perf_counter(), git_commit()
    for family, scale, cells in plan:  # family by family: sb3 rows read the study cells' tunes
        work, out = r.work / family.subdir, results / family.subdir
        study = Study(
            scale, work, out, r.command(), r.tiny, r.commit, r.time_limit, t0, code, family
        )
        finished = functools.partial(_cell_finished, study, results, page, r.pages)
        if r.jobs == 1:
            stopped = _cells_here(study, cells, failed, finished)
        else:
            stopped = _cells_in_processes(r, study, cells, failed, finished)
        if stopped:
            break
    if r.pages and (any(results.glob("*/eval.json")) or any(results.glob("*/*/eval.json"))):
        write_pages(results, page)
        print(f"wrote {page} from {results}")
    if failed:
        print(f"failed cells: {', '.join(failed)}", file=sys.stderr)
    return not (failed or stopped)
