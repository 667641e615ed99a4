"""The training loop every JAX algorithm shares: seeds vmapped, chunks jitted, nothing lost.

``train(run, algo_cfg)`` trains ``run.seeds`` seeds in one compiled program. Between chunks
it logs curves, shows progress, stops on non-finite values (keeping the last good checkpoint)
and writes an Orbax checkpoint; at the end it evaluates each seed deterministically, exports a
policy file per seed and writes ``summary.json``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import operator
import platform
import sys
import time
from importlib import metadata
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import yaml

from eval.rollout import stacked_rollouts, study_env
from hardware.metrics import over_seeds
from train import parallel
from train.algos import trainer_class
from train.checkpoint import Checkpointer
from train.common import init_batch, make_env
from train.config import RunConfig
from train.export import export_policy
from train.logger import CurveLogger, progress_bar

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


class NonFiniteError(RuntimeError):
    """Training produced NaN/inf; the message names the seed, step and quantity."""


def default_run_name(run: RunConfig) -> str:
    env = run.env.removeprefix("WidowxReach-").removesuffix("-v0").lower()
    return f"{run.algo}_{env}_{run.obs}_{time.strftime('%Y%m%d-%H%M%S')}"


def versions() -> dict:
    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    out["devices"] = [str(d) for d in jax.devices()]
    return out


def save_config(run_dir: Path, run: RunConfig, algo_cfg) -> None:
    data = {"run": run.to_dict(), "algo": _plain(algo_cfg.to_dict())}
    (run_dir / "config.yaml").write_text(yaml.safe_dump(data, sort_keys=False))


def load_config(run_dir: Path):
    """The resolved configs saved with a run (for ``--resume``)."""
    path = run_dir / "config.yaml"
    if not path.exists():
        raise FileNotFoundError(f"{run_dir} has no config.yaml: not a run directory to resume")
    data = yaml.safe_load(path.read_text())
    run = RunConfig(**data["run"])
    cls = trainer_class(run.algo).Config
    hidden = data["algo"].get("hidden")
    algo = cls(**{**data["algo"], **({"hidden": tuple(hidden)} if hidden else {})})
    return run, algo


def _plain(d: dict) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def check_finite(metrics: dict, state, seeds: list[int], step: int) -> None:
    """Raise ``NonFiniteError`` naming the first seed and quantity that is not finite."""
    episode_keys = {"return", "distance"} | {k for k in metrics if k.startswith("success_")}
    for key, values in metrics.items():
        if key in episode_keys:
            continue  # NaN there only means no episode finished in this chunk
        bad = ~np.isfinite(np.asarray(values))
        if bad.any():
            seed = seeds[int(np.argmax(bad))]
            raise NonFiniteError(f"seed {seed}: {key} is not finite at env step {step}")
    flags = jax.device_get(_finite_per_seed(state))  # small bools, not the whole state
    for name, finite in flags.items():
        if not finite.all():
            seed = seeds[int(np.argmin(finite))]
            raise NonFiniteError(f"seed {seed}: parameter {name} is not finite at env step {step}")


@jax.jit
def _finite_per_seed(state):
    """Per floating leaf, whether each seed's slice (leading axis) is all finite, on device."""
    floats = {
        jax.tree_util.keystr(path): leaf
        for path, leaf in jax.tree_util.tree_leaves_with_path(state)
        if jnp.issubdtype(leaf.dtype, jnp.floating)
    }
    return {k: jnp.isfinite(v).reshape(v.shape[0], -1).all(axis=1) for k, v in floats.items()}


def train(run: RunConfig, algo_cfg, *, resume: bool = False, quiet: bool = False) -> dict:
    """Train ``run.seeds`` seeds of ``run.algo`` together; returns the summary dict."""
    run_dir = Path(run.runs_dir) / run.run
    if jax.process_index() > 0:  # multi-host: each extra process keeps its own copy
        run_dir = run_dir / f"process_{jax.process_index()}"
    run_dir.mkdir(parents=True, exist_ok=True)
    seeds = [run.seed + i for i in range(run.seeds)]
    env = make_env(run.env, run.env_kwargs())
    cls = trainer_class(run.algo)
    algo_cfg = (
        algo_cfg.with_budget(run.total_steps) if hasattr(algo_cfg, "with_budget") else algo_cfg
    )
    trainer = cls(env, algo_cfg)
    n_chunks = max(1, math.ceil(run.total_steps / trainer.steps_per_chunk))
    if not resume:
        save_config(run_dir, run, algo_cfg)
        (run_dir / "versions.json").write_text(json.dumps(versions(), indent=2))

    hyper = jax.tree.map(lambda x: jnp.broadcast_to(x, (len(seeds),)), algo_cfg.hyper())
    keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
    chunk = jax.jit(jax.vmap(trainer.chunk), donate_argnums=0)

    t0 = time.perf_counter()
    state = jax.block_until_ready(init_batch(trainer, keys, hyper))
    ckpt = Checkpointer(run_dir / "checkpoints")
    done_chunks = 0
    if resume and ckpt.latest() is not None:
        done_chunks, state = ckpt.restore(state)
    mesh = parallel.device_mesh()
    if mesh is not None:  # spread the env batch (and replay buffer) over every device
        shardings = parallel.state_shardings(state, algo_cfg.num_envs, mesh)
        state = jax.device_put(state, shardings)
        out = (shardings, parallel.replicated(mesh))
        chunk = jax.jit(jax.vmap(trainer.chunk), donate_argnums=0, out_shardings=out)
    logger = CurveLogger(
        run_dir, seeds, resume_step=done_chunks * trainer.steps_per_chunk if resume else None
    )
    prior_wall = _prior_wall(run_dir) if resume else 0.0

    compile_s = None
    with progress_bar() as bar:
        task = bar.add_task(
            f"{run.algo} {run.env} x{len(seeds)}",
            total=n_chunks * trainer.steps_per_chunk,
            completed=done_chunks * trainer.steps_per_chunk,
            status="compiling…",
            visible=not quiet,
        )
        for c in range(done_chunks, n_chunks):
            tc = time.perf_counter()
            state, metrics = chunk(state, hyper)
            metrics = jax.device_get(metrics)
            now = time.perf_counter()
            if compile_s is None:
                compile_s = now - tc
            steps = (c + 1) * trainer.steps_per_chunk
            check_finite(metrics, state, seeds, steps)
            wall = prior_wall + now - t0
            for i, seed in enumerate(seeds):
                row = {"env_steps": steps, "wall_time": round(wall, 3)}
                row.update({k: float(np.asarray(v)[i]) for k, v in metrics.items()})
                logger.log(seed, row)
            sps = trainer.steps_per_chunk * len(seeds) / max(now - tc, 1e-9)
            status = (
                f"{sps:,.0f} steps/s  return {np.nanmean(metrics['return']):.3f}  "
                f"SR@50 {np.nanmean(metrics['success_50mm']):.2f}  "
                f"SR@5 {np.nanmean(metrics['success_5mm']):.2f}"
            )
            bar.update(task, completed=steps, status=status)
            if (c + 1) % run.checkpoint_every == 0 or c + 1 == n_chunks:
                ckpt.save(c + 1, state)
                _write_wall(run_dir, wall)
    ckpt.close()
    logger.close()
    train_wall = prior_wall + time.perf_counter() - t0
    return finish(run, algo_cfg, trainer, state, seeds, run_dir, train_wall, compile_s)


def finish(run, algo_cfg, trainer, state, seeds, run_dir: Path, train_wall, compile_s) -> dict:
    """Evaluate each seed (``eval.rollout``: the study's reward and ``EVAL_SEED``'s episodes,
    as ``mjx-reach eval``), export, write the summary."""
    eval_env = study_env(run.env, run.env_kwargs())
    rollouts = stacked_rollouts(eval_env, trainer.act, state, run.eval_episodes)  # all seeds
    per_seed = {}
    for i, (seed, metrics) in enumerate(zip(seeds, rollouts.metrics(), strict=True)):
        seed_state = jax.tree.map(operator.itemgetter(i), state)
        per_seed[seed] = metrics
        export_policy(
            run_dir / f"seed_{seed}" / "policy.npz",
            trainer.export(seed_state),
            algorithm=run.algo,
            seed=seed,
            env_name=run.env,
            env_kwargs=run.env_kwargs(),
            metrics={**metrics, "train_wall_s": train_wall},
        )
    mean, std = over_seeds(per_seed)
    summary = {
        "algo": run.algo,
        "env": run.env,
        "obs": run.obs,
        "env_options": run.env_options,
        "seeds": seeds,
        "total_steps_per_seed": run.total_steps,
        "train_wall_s": train_wall,  # every seed trained for the whole batched run
        "amortised_wall_s_per_seed": train_wall / len(seeds),
        "compile_s": compile_s,
        "eval": per_seed,
        "eval_mean": mean,
        "eval_std": std,
        "algo_config": _plain(dataclasses.asdict(algo_cfg)),
    }
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    return summary


def _write_wall(run_dir: Path, wall: float) -> None:
    (run_dir / "wall_time.json").write_text(json.dumps({"train_wall_s": wall}))


def _prior_wall(run_dir: Path) -> float:
    path = run_dir / "wall_time.json"
    return json.loads(path.read_text())["train_wall_s"] if path.exists() else 0.0
