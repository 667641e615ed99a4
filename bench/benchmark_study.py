"""The study end to end (``make benchmark-study``): tune, train, evaluate, pick a seed, report.

Two families of cells, each one algorithm of ``train.algos.ALGOS`` on Env1 or Env2:

* ``study`` — the like-for-like reproduction: the study's observation (``paper``; the HER
  agents its ``dict``), its −d² reward, its sizes (8 envs for the on-policy agents; small
  off-policy batches, ``STUDY_SIZES``), hyperparameters tuned as the study did (Optuna TPE +
  median pruner, 100 trials × 10k env steps, JAX trials batched in one program, scored with −d²
  on the fixed evaluation episodes), then 10 seeds × 200k steps in one program;
* ``mjx`` — how far past the study the same agents go: the goal-aware layout (``goal``; HER
  ``dict``), the bundled hyperparameters, rewards and budgets of ``train/hparams``;
* ``sb3`` — reference rows of the study's library family: the Stable-Baselines3 agents on the
  Gymnasium env (MuJoCo C), study settings with the bundled SB3 hyperparameters (not tuned),
  seeds in parallel CPU processes; by default the on-policy ones (``SB3_DEFAULT``), which fit
  10 seeds × 200k steps in minutes on 16 cores.

Each cell runs phases ``tune`` (study family) → ``train`` (10 seeds batched; the runner's
summary) → ``eval`` (100 deterministic episodes per seed on MJX, the random policy beside it);
once every cell has its table numbers, ``best`` (the best seed by return — the study's rule
for the robot — copied to ``best_policy.npz`` and evaluated again in position mode and, where
PyBullet is installed, on PyBullet). Every phase leaves a file; a rerun skips what is done,
resumes a cut-off training from its checkpoint and an Optuna study from its storage, so a
cut-off study picks up per cell.
``--time-limit`` starts no new phase after that many seconds. A cell's Optuna study lives in
``<runs-dir>/tune/<cell>/``, its phase times in ``phases.jsonl`` there and in its run directory;
the report (``eval.study_report``) goes to ``--out``.

    python bench/benchmark_study.py                      # make benchmark-study (GPU, full scale)
    python bench/benchmark_study.py --cpu                # reduced CPU scale (CPU_SCALE below)
    python bench/benchmark_study.py --tiny --runs-dir /tmp/runs --out /tmp/results.md   # smoke
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import sys
import time
import traceback
from pathlib import Path

ENVS = {"env1": "WidowxReach-Fixed-v0", "env2": "WidowxReach-Random-v0"}
FAMILIES = ("study", "mjx", "sb3")
STUDY_REWARD_OPTION = {"reward": "dense"}
"""The study's reward, −d² (``mjx_reach.task.STUDY_REWARD``), as a training env option."""


@dataclasses.dataclass(frozen=True)
class Scale:
    """How big the study is: seeds, steps, evaluation episodes and the Optuna budget."""

    seeds: int = 10
    steps: int = 200_000
    episodes: int = 100
    tune_trials: int = 100
    tune_steps: int = 10_000
    tune_batch: int = 50
    mjx_steps: int | None = None  # None: the bundled budget of train/hparams
    checkpoint_every: int = 25  # chunks: a few checkpoints per run (each holds replay buffers)


FULL_SCALE = Scale()
"""The study's protocol."""
CPU_SCALE = Scale(
    seeds=3,
    steps=20_000,
    episodes=20,
    tune_trials=8,
    tune_steps=2_000,
    tune_batch=4,
    mjx_steps=20_000,
    checkpoint_every=5,
)
"""``--cpu``: a 2-core CPU in tens of minutes; every number on the page says this scale."""
TINY_SCALE = Scale(
    seeds=2,
    steps=1,
    episodes=10,
    tune_trials=2,
    tune_steps=1,
    tune_batch=2,
    mjx_steps=1,
    checkpoint_every=1,
)
"""``--tiny``: one chunk per run and per trial: checks the pipeline end to end."""

SB3_DEFAULT = ("sb3_a2c", "sb3_ppo", "sb3_trpo")
"""SB3 algorithms of the ``sb3`` family unless ``--algos`` names others (the off-policy ones
train one gradient step per env step on one CPU core each: hours at 200k steps)."""
SB3_ONE_ENV = ("sb3_trpo",)
"""Trained on one env, as the study (8 parallel envs for A2C/ACKTR/PPO only)."""

STUDY_SIZES = {
    "onpolicy": dict(num_envs=8),
    "offpolicy": dict(
        num_envs=16,
        collect_steps=1,
        grad_steps=4,
        batch_size=256,
        buffer_size=200_000,
        learning_starts=1000,
        hidden=(64, 64),
    ),
}
"""Study-family sizes (applied where the config has the field): the study's 8 parallel envs
for A2C/ACKTR/PPO; for the off-policy agents 16 envs × 4 gradient steps on 256-transition
batches (update-to-data 1/4) and Stable-Baselines' 64×64 networks, so a 200k-step seed keeps
its whole history in the buffer."""

TINY = dict(
    num_envs=16,
    rollout_len=8,
    minibatches=2,
    epochs=2,
    updates_per_chunk=1,
    inverse_every=1,  # ACKTR: it must divide updates_per_chunk
    iterations_per_chunk=2,
    hidden=(16, 16),
    batch_size=32,
    learning_starts=32,
    buffer_size=3200,
)
"""Tiny settings (``--tiny``), each applied where the algorithm's config has the field."""


@dataclasses.dataclass(frozen=True)
class Cell:
    """One algorithm on one env in one family: its run directory and tuning directory."""

    family: str
    algo: str
    env_short: str
    obs: str

    @property
    def env(self) -> str:
        return ENVS[self.env_short]

    @property
    def name(self) -> str:
        base = f"{self.algo}_{self.env_short}_{self.obs}"
        return f"{base}_mjx" if self.family == "mjx" else base


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--algos", nargs="+", help="algorithms (default: every one in train.algos)")
    p.add_argument("--families", nargs="+", choices=FAMILIES, default=list(FAMILIES))
    p.add_argument("--envs", nargs="+", choices=list(ENVS), default=list(ENVS))
    p.add_argument("--obs", nargs="+", help="only these layouts (default: each family's)")
    p.add_argument("--seeds", type=int, help="seeds per run (default: the scale's)")
    p.add_argument("--steps", type=int, help="env steps per seed, study family")
    p.add_argument("--episodes", type=int, help="evaluation episodes per seed")
    p.add_argument("--trials", type=int, help="Optuna trials per study cell")
    p.add_argument("--mjx-steps", type=int, help="env steps per seed, mjx family (bundled)")
    p.add_argument("--runs-dir", type=Path, default=Path("runs/study"), help="run directories")
    p.add_argument("--out", type=Path, default=Path("docs/results.md"), help="the report")
    p.add_argument(
        "--no-transfer", action="store_true", help="no position/PyBullet rows for the best seed"
    )
    p.add_argument("--retrain", action="store_true", help="redo every phase of the cells run")
    p.add_argument("--time-limit", type=float, help="start no phase after this many seconds")
    p.add_argument("--no-report", action="store_true", help="run the phases only")
    p.add_argument("--report-only", action="store_true", help="rewrite the report only")
    p.add_argument("--best-only", action="store_true", help="only the best-seed phase")
    p.add_argument("--device-label", default=None, help="device named on the page")
    scale = p.add_mutually_exclusive_group()
    scale.add_argument("--cpu", action="store_true", help="reduced CPU run (CPU_SCALE)")
    scale.add_argument("--tiny", action="store_true", help="CPU smoke test (TINY_SCALE)")
    args = p.parse_args(argv)
    base = TINY_SCALE if args.tiny else CPU_SCALE if args.cpu else FULL_SCALE
    given = {
        "seeds": args.seeds,
        "steps": args.steps,
        "episodes": args.episodes,
        "tune_trials": args.trials,
        "mjx_steps": args.mjx_steps,
    }
    args.scale = dataclasses.replace(base, **{k: v for k, v in given.items() if v is not None})
    args.no_transfer = args.no_transfer or args.tiny
    return args


def is_offpolicy(algo: str) -> bool:
    from train.algos import trainer_class
    from train.offpolicy import OffPolicyConfig

    return issubclass(trainer_class(algo).Config, OffPolicyConfig)


def uses_her(algo: str) -> bool:
    from train.algos import trainer_class

    return bool(getattr(trainer_class(algo), "use_her", False))


def jax_algorithms() -> list[str]:
    """The JAX algorithms of the registry, in its order (SB3 entries give the SB3 rows)."""
    from train.algos import ALGOS

    return [name for name, entry in ALGOS.items() if getattr(entry, "is_jax", True)]


def sb3_algorithms() -> list[str]:
    from train.algos import ALGOS

    return [name for name, entry in ALGOS.items() if not getattr(entry, "is_jax", True)]


def family_algorithms(family: str, chosen: list[str] | None) -> list[str]:
    """The algorithms of a family: JAX ones for study/mjx, SB3 ones for sb3 (``chosen`` filters)."""
    pool = sb3_algorithms() if family == "sb3" else jax_algorithms()
    return (
        [a for a in pool if a in chosen]
        if chosen
        else [a for a in pool if family != "sb3" or a in SB3_DEFAULT]
    )


def cells(args) -> list[Cell]:
    """Every cell to run, study family first (the tables' like-for-like rows)."""
    out = []
    for family in args.families:
        for algo in family_algorithms(family, args.algos):
            her = algo.endswith("_her") if family == "sb3" else uses_her(algo)
            obs = "dict" if her else "goal" if family == "mjx" else "paper"
            if args.obs and obs not in args.obs:
                continue
            out += [Cell(family, algo, env, obs) for env in args.envs]
    return out


def _fit(values: dict, config_cls) -> dict:
    names = {f.name for f in dataclasses.fields(config_cls)}
    return {k: v for k, v in values.items() if k in names}


def study_overrides(cell: Cell, args) -> dict:
    """The study family's fixed settings for a cell: reward, sizes (and ``TINY``)."""
    from train.algos import trainer_class

    cls = trainer_class(cell.algo).Config
    sizes = STUDY_SIZES["offpolicy" if is_offpolicy(cell.algo) else "onpolicy"]
    out = {**STUDY_REWARD_OPTION, **_fit(sizes, cls)}
    if args.tiny:
        out.update(_fit(TINY, cls))
    return out


def _yaml_value(value) -> str:
    return json.dumps(list(value) if isinstance(value, tuple) else value)


def tune_cell(cell: Cell, args, tune_dir: Path) -> dict:
    """Optuna as the study: TPE + median pruner, ``tune_trials`` × ``tune_steps``, JAX trials
    ``tune_batch`` to a program, through ``mjx-reach tune``; the best values and provenance."""
    import jax

    from train.cli import build_parser
    from train.tune import cmd_tune

    scale = args.scale
    tune_dir.mkdir(parents=True, exist_ok=True)
    fixed = study_overrides(cell, args)
    argv = [
        "tune",
        "--algo",
        cell.algo,
        "--env",
        cell.env,
        "--obs",
        cell.obs,
        "--trials",
        str(scale.tune_trials),
        "--steps",
        str(scale.tune_steps),
        "--batch",
        str(scale.tune_batch),
        "--study",
        cell.name,
        "--storage",
        f"sqlite:///{tune_dir / 'optuna.db'}",
        "--out",
        str(tune_dir / "best.yaml"),
        "--eval-episodes",
        str(scale.episodes),
        "--fail-stale",
    ]
    for key, value in fixed.items():
        argv += ["--set", f"{key}={_yaml_value(value)}"]
    t0 = time.perf_counter()
    if cmd_tune(build_parser().parse_args(argv)) != 0:
        raise RuntimeError(f"tuning {cell.name} failed")
    import optuna

    study = optuna.load_study(study_name=cell.name, storage=f"sqlite:///{tune_dir / 'optuna.db'}")
    states = [t.state.name for t in study.get_trials(deepcopy=False)]
    provenance = {
        "study": cell.name,
        "sampler": "TPE",
        "pruner": "median",
        "trials": len(states),
        "complete": states.count("COMPLETE"),
        "pruned": states.count("PRUNED"),
        "steps_per_trial": scale.tune_steps,
        "batch": scale.tune_batch,
        "best_value": study.best_value,
        "best_params": study.best_params,
        "fixed": {k: list(v) if isinstance(v, tuple) else v for k, v in fixed.items()},
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "device": str(jax.devices()[0].device_kind),
        "wall_s": time.perf_counter() - t0,
    }
    (tune_dir / "tune.json").write_text(json.dumps(provenance, indent=2))
    return provenance


def train_cell(cell: Cell, args, run_dir: Path, tuned: dict) -> None:
    """Train the cell's seeds in one program (resuming a checkpointed, unfinished run)."""
    from train.algos import get
    from train.config import RunConfig, resolve
    from train.runner import load_config, train

    scale = args.scale
    if (run_dir / "checkpoints").is_dir() and (run_dir / "config.yaml").is_file():
        run, cfg = load_config(run_dir)
        train(run, cfg, resume=True, quiet=True)
        return
    shutil.rmtree(run_dir, ignore_errors=True)  # cut off before its first checkpoint
    config_cls = get(cell.algo).config_class()
    flags = {
        "obs": cell.obs,
        "seeds": scale.seeds,
        "run": cell.name,
        "runs_dir": str(run_dir.parent),
        "eval_episodes": scale.episodes,
        "checkpoint_every": scale.checkpoint_every,
    }
    if cell.family == "study":
        overrides = [study_overrides(cell, args), tuned, {**flags, "total_steps": scale.steps}]
    elif cell.family == "sb3":
        envs = 1 if cell.algo in SB3_ONE_ENV or "her" in cell.algo else 8
        overrides = [
            {**STUDY_REWARD_OPTION, "num_envs": envs},
            {**flags, "total_steps": 1_000 if args.tiny else scale.steps},
        ]
    else:
        budget = {"total_steps": scale.mjx_steps} if scale.mjx_steps else {}
        sizes = _fit(TINY, config_cls) if args.tiny else {}
        if args.cpu and is_offpolicy(cell.algo):  # the bundled off-policy sizes are GPU-sized
            from train.offpolicy import CPU_SCALE as OFFPOLICY_CPU

            sizes = {**OFFPOLICY_CPU, **sizes}
        overrides = [sizes, {**flags, **budget}]
    run, cfg = resolve(
        config_cls, RunConfig(algo=cell.algo, env=cell.env), overrides, cell.env, cell.obs
    )
    train(run, cfg, quiet=True)


def eval_cell(run_dir: Path, episodes: int) -> dict:
    """100 deterministic episodes per seed on MJX (−d², the fixed evaluation goals) and the
    random policy on the same goals, saved as ``eval_mjx.json``."""
    from eval.evaluate import evaluate_run, load_run

    result = evaluate_run(load_run(run_dir), "mjx", episodes)
    data = {
        "episodes": episodes,
        "per_seed": result.per_seed,
        "random": result.random,
        "timing": result.timing,
    }
    (run_dir / "eval_mjx.json").write_text(json.dumps(data, indent=2, default=float))
    return data


def best_cell(run_dir: Path, episodes: int, transfer: bool) -> dict:
    """The best seed by return (the study's rule for the robot): copied to ``best_policy.npz``
    and evaluated again in position mode on MJX and, with PyBullet installed, on PyBullet
    (rows an earlier run of it left in ``best.json`` are kept)."""
    from eval.evaluate import EvalError, evaluate_run, policy_run

    per_seed = json.loads((run_dir / "eval_mjx.json").read_text())["per_seed"]
    seed = max(per_seed, key=lambda s: per_seed[s]["return"])
    shutil.copyfile(run_dir / f"seed_{seed}" / "policy.npz", run_dir / "best_policy.npz")
    path = run_dir / "best.json"
    out = json.loads(path.read_text()) if path.is_file() else {}
    out.pop("pybullet_skipped", None)
    out.update(seed=int(seed), kinematic=per_seed[seed])
    if transfer and "position" not in out:
        single = policy_run(run_dir / "best_policy.npz")
        single.policies[0].meta["env"]["dynamics"] = "position"
        out["position"] = next(
            iter(evaluate_run(single, "mjx", episodes, random=False).per_seed.values())
        )
    if transfer and "pybullet" not in out:
        try:
            bullet = evaluate_run(
                policy_run(run_dir / "best_policy.npz"), "pybullet", episodes, random=False
            )
            out["pybullet"] = next(iter(bullet.per_seed.values()))
        except EvalError as exc:
            out["pybullet_skipped"] = str(exc)
    (run_dir / "best.json").write_text(json.dumps(out, indent=2, default=float))
    return out


def _pybullet_pending(run_dir: Path, args) -> bool:
    """A best seed evaluated where PyBullet was missing (the GPU image), now that it is here."""
    import importlib.util

    best = json.loads((run_dir / "best.json").read_text())
    return (
        "pybullet_skipped" in best
        and not args.no_transfer
        and importlib.util.find_spec("pybullet") is not None
    )


def log_phase(run_dir: Path, cell: Cell, phase: str, seconds: float, **extra) -> None:
    import jax

    row = {
        "cell": cell.name,
        "family": cell.family,
        "algo": cell.algo,
        "env": cell.env,
        "phase": phase,
        "seconds": round(seconds, 2),
        "device": jax.devices()[0].device_kind,
        "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        **extra,
    }
    run_dir.mkdir(parents=True, exist_ok=True)
    with open(run_dir / "phases.jsonl", "a") as f:
        f.write(json.dumps(row) + "\n")
    print(f"{cell.name}: {phase} {seconds:.1f} s", flush=True)


def run_cell(cell: Cell, args, t_start: float, best: bool) -> bool:
    """The phases of one cell that are not done yet — tune, train and eval, or (``best``) the
    best seed's — False once the time limit stops it."""
    from train.config import load_yaml, sections

    run_dir = args.runs_dir / cell.name
    tune_dir = args.runs_dir / "tune" / cell.name
    scale = args.scale
    if args.retrain and not best:  # every phase again, tuning included
        for path in (run_dir, tune_dir):
            shutil.rmtree(path, ignore_errors=True)

    def time_left() -> bool:
        return args.time_limit is None or time.perf_counter() - t_start < args.time_limit

    if best:
        if (run_dir / "eval_mjx.json").is_file() and (
            not (run_dir / "best.json").is_file() or _pybullet_pending(run_dir, args)
        ):
            if not time_left():
                return False
            t0 = time.perf_counter()
            seed = best_cell(run_dir, scale.episodes, not args.no_transfer)["seed"]
            log_phase(run_dir, cell, "best", time.perf_counter() - t0, seed=seed)
        return True
    tuned = {}
    if cell.family == "study":
        if not (tune_dir / "tune.json").is_file():
            if not time_left():
                return False
            t0 = time.perf_counter()
            prov = tune_cell(cell, args, tune_dir)
            log_phase(
                tune_dir,
                cell,
                "tune",
                time.perf_counter() - t0,
                trials=prov["trials"],
                best_value=prov["best_value"],
            )
        tuned = sections(load_yaml(tune_dir / "best.yaml"), cell.env, cell.obs)
        tuned.pop("obs", None)
    if not (run_dir / "summary.json").is_file():
        if not time_left():
            return False
        t0 = time.perf_counter()
        train_cell(cell, args, run_dir, tuned)
        summary = json.loads((run_dir / "summary.json").read_text())
        log_phase(
            run_dir,
            cell,
            "train",
            time.perf_counter() - t0,
            seeds=len(summary["seeds"]),
            steps=summary["total_steps_per_seed"],
            train_wall_s=summary["train_wall_s"],
            compile_s=summary["compile_s"],
        )
    if not (run_dir / "eval_mjx.json").is_file():
        if not time_left():
            return False
        t0 = time.perf_counter()
        eval_cell(run_dir, scale.episodes)
        log_phase(run_dir, cell, "eval", time.perf_counter() - t0)
    return True


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.tiny or args.cpu:
        import jax

        jax.config.update("jax_platforms", "cpu")
    t_start = time.perf_counter()
    failed, stopped = [], False
    # every table cell first, then the best seeds' transfer rows
    passes = (True,) if args.best_only else (False, True)
    todo = [] if args.report_only else [(c, b) for b in passes for c in cells(args)]
    for cell, best in todo:
        if any(f.startswith(f"{cell.name} ") for f in failed):
            continue
        try:
            if not run_cell(cell, args, t_start, best):
                stopped = True
                print(f"time limit: stopping before {cell.name}; rerun to resume", flush=True)
                break
        except Exception as exc:  # keep the other cells of a long study
            traceback.print_exc()
            failed.append(f"{cell.name} failed: {type(exc).__name__}: {exc}")
    if args.no_report:
        return 1 if failed else 0
    from eval.study_report import study_report

    done = [c for c in cells(args) if (args.runs_dir / c.name / "eval_mjx.json").is_file()]
    if not done:
        print("no cell finished; nothing to report", file=sys.stderr)
        return 1
    paths = study_report(
        args.runs_dir,
        [(c.family, c.name) for c in done],
        args.out,
        scale=dataclasses.asdict(args.scale),
        notes=failed,
        device=args.device_label,
        partial=stopped,
    )
    print(f"wrote {args.out} ({len(paths) - 1} more files in {args.out.with_suffix('')})")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
