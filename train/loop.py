"""The one JAX training loop (runner, tune and the benchmarks call it) and its evaluation.

``train`` builds every row's state (``init_batch``), compiles ``jit(vmap(trainer.chunk))``
(ahead of time, so ``compile_s`` and the chunk times stay apart) and runs chunks; after each it
stops on non-finite values, hands a ``Chunk`` to ``progress_fn``, saves through
``checkpoint_fn`` and asks ``should_stop``. Rows are seeds (the runner) or tuning
trials (``tune``): their dynamic hyperparameters (``hyper``) carry a leading axis.

``evaluate`` plays the study's deterministic evaluation for every row at once through
``eval.rollout``: the study's −d² reward and the goals of ``EVAL_SEED``, as ``mjx-reach eval``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from eval.rollout import Evaluator, study_env
from train import parallel
from train.common import init_batch


class NonFiniteError(RuntimeError):
    """Training produced NaN/inf; the message names the row (seed), step and quantity."""


@dataclass
class Chunk:
    """What ``progress_fn`` sees after a chunk: per-row metrics as NumPy arrays."""

    index: int  # chunks done, this one included
    env_steps: int  # per row
    metrics: dict
    seconds: float  # wall time of this chunk (compilation comes before the first)
    state: Any


@dataclass
class Result:
    state: Any
    chunks: int  # chunks done in all (resumed ones included)
    compile_s: float | None  # compiling the chunk (None: no chunk ran)
    wall_s: float  # init + chunks, evaluation excluded


def num_chunks(trainer, total_steps: int) -> int:
    """Chunks that cover ``total_steps`` env steps per row (at least one)."""
    return max(1, -(-total_steps // trainer.steps_per_chunk))


def train(
    trainer,
    hyper: dict,
    keys: jax.Array,
    chunks: int,
    *,
    restore: Callable[[Any], tuple[int, Any]] | None = None,
    progress_fn: Callable[[Chunk], None] | None = None,
    checkpoint_fn: Callable[[int, Any], None] | None = None,
    should_stop: Callable[[Chunk], bool] | None = None,
    row_names: list[str] | None = None,
    check: bool = True,
) -> Result:
    """Train one row per key up to ``chunks`` chunks; see the module docstring.

    ``restore(state) -> (chunks_done, state)`` continues a saved run (the fresh state gives the
    shapes). ``row_names`` name rows in the non-finite error (default ``row <i>``); ``check``
    False leaves non-finite values to the caller (tuning fails such trials one by one).
    """
    rows = row_names or [f"row {i}" for i in range(len(keys))]
    t0 = time.perf_counter()
    state = jax.block_until_ready(init_batch(trainer, keys, hyper))
    done = 0
    if restore is not None:
        done, state = restore(state)
    step = jax.jit(jax.vmap(trainer.chunk), donate_argnums=0)
    mesh = parallel.device_mesh()
    if mesh is not None:  # spread the env batch (and replay buffer) over every device
        shardings = parallel.state_shardings(state, trainer.cfg.num_envs, mesh)
        state = parallel.place(state, shardings)
        out = (shardings, parallel.replicated(mesh))
        step = jax.jit(jax.vmap(trainer.chunk), donate_argnums=0, out_shardings=out)
    compile_s = None
    if done < chunks:  # compiled ahead of the first chunk, so chunk times are run times
        tc = time.perf_counter()
        step = step.lower(state, hyper).compile()
        compile_s = time.perf_counter() - tc
    for c in range(done, chunks):
        tc = time.perf_counter()
        state, metrics = step(state, hyper)
        metrics = jax.device_get(metrics)
        done = c + 1
        update = Chunk(
            done, done * trainer.steps_per_chunk, metrics, time.perf_counter() - tc, state
        )
        if check:
            check_finite(metrics, state, rows, update.env_steps)
        if progress_fn is not None:
            progress_fn(update)
        if checkpoint_fn is not None:
            checkpoint_fn(done, state)
        if should_stop is not None and should_stop(update):
            break
    return Result(state, done, compile_s, time.perf_counter() - t0)


def check_finite(metrics: dict, state, rows: list[str], step: int) -> None:
    """Raise ``NonFiniteError`` naming the first row and quantity that is not finite."""
    episode_keys = {"return", "distance"} | {k for k in metrics if k.startswith("success_")}
    for key, values in metrics.items():
        if key in episode_keys:
            continue  # NaN there only means no episode finished in this chunk
        bad = ~np.isfinite(np.asarray(values))
        if bad.any():
            row = rows[int(np.argmax(bad))]
            raise NonFiniteError(f"{row}: {key} is not finite at env step {step}")
    flags = jax.device_get(_finite_per_row(state))  # small bools, not the whole state
    for name, finite in flags.items():
        if not finite.all():
            row = rows[int(np.argmin(finite))]
            raise NonFiniteError(f"{row}: parameter {name} is not finite at env step {step}")


@jax.jit
def _finite_per_row(state):
    """Per floating leaf, whether each row's slice (leading axis) is all finite, on device."""
    floats = {
        jax.tree_util.keystr(path): leaf
        for path, leaf in jax.tree_util.tree_leaves_with_path(state)
        if jnp.issubdtype(leaf.dtype, jnp.floating)
    }
    return {k: jnp.isfinite(v).reshape(v.shape[0], -1).all(axis=1) for k, v in floats.items()}


def evaluator(trainer, env_name: str, env_kwargs: dict, episodes: int) -> Evaluator:
    """``evaluator(states) -> Rollouts``: the study's evaluation of every row at once, compiled
    once (benchmarks evaluate after every chunk)."""
    return Evaluator(study_env(env_name, env_kwargs), trainer.act, episodes)


def evaluate(trainer, states, env_name: str, env_kwargs: dict, episodes: int) -> list[dict]:
    """The study's metrics of each row of ``states``: ``episodes`` deterministic episodes
    scored with ``STUDY_REWARD`` on the goals of ``EVAL_SEED`` (as ``mjx-reach eval``)."""
    return evaluator(trainer, env_name, env_kwargs, episodes)(states).metrics()
