"""The one JAX training loop (runner, tune and the benchmarks call it) and its evaluation.

``train`` builds every row's state (``init_batch``), compiles ``jit(vmap(trainer.chunk))``
(ahead of time, so ``compile_s`` and the chunk times stay apart) and runs chunks; after each it
hands a ``Chunk`` to ``progress_fn``, saves through ``checkpoint_fn`` and asks ``should_stop``.
Rows are seeds (the runner) or tuning trials (``tune``): their dynamic hyperparameters
(``hyper``) carry a leading axis.

Rows are independent experiments, so a row whose chunk ends in NaN/inf (a loss or a parameter)
is frozen inside the compiled step at its state before that chunk, its last finite one, while
the others train on (``Result.diverged`` names it, the step and the quantity); only when every
row has diverged does training stop with ``NonFiniteError``.

``evaluate`` plays the study's deterministic evaluation for every row at once through
``eval.rollout``: the study's −d² reward and the goals of ``EVAL_SEED``, as ``mjx-reach eval``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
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
    diverged: dict = field(default_factory=dict)  # rows frozen by this chunk (``Result``'s form)


@dataclass
class Result:
    state: Any
    chunks: int  # chunks done in all (resumed ones included)
    compile_s: float | None  # compiling the chunk (None: no chunk ran)
    wall_s: float  # init + chunks, evaluation excluded
    diverged: dict = field(default_factory=dict)  # row -> "<quantity> is not finite at env step N"


EPISODE_METRICS = ("return", "distance")
"""Per-episode metrics (with ``success_*``): NaN there only means no episode ended in the chunk."""


def _is_episode_metric(key: str) -> bool:
    return key in EPISODE_METRICS or key.startswith("success_")


def finite_flags(state, metrics: dict) -> dict:
    """Per row, whether each loss-like metric and each floating leaf of ``state`` is finite:
    ``{"<metric>" | "parameter <path>": bool array (rows,)}``, losses first."""

    def rows(x):
        return jnp.isfinite(x).reshape(x.shape[0], -1).all(axis=1)

    flags = {k: rows(v) for k, v in metrics.items() if not _is_episode_metric(k)}
    for path, leaf in jax.tree_util.tree_leaves_with_path(state):
        if jnp.issubdtype(leaf.dtype, jnp.floating):
            flags[f"parameter {jax.tree_util.keystr(path)}"] = rows(leaf)
    return flags


def newly_diverged(flags: dict, frozen: np.ndarray, rows: list[str], env_steps: int) -> dict:
    """``{row name: "<first quantity> is not finite at env step N"}`` for every row that is
    not finite in ``flags`` (host arrays) and not already ``frozen``."""
    out = {}
    for i, name in enumerate(rows):
        bad = [k for k, finite in flags.items() if not finite[i]]
        if bad and not frozen[i]:
            out[name] = f"{bad[0]} is not finite at env step {env_steps}"
    return out


def _frozen_on_divergence(chunk):
    """``chunk`` over every row, each row that is frozen or ends it not finite keeping the
    state it started from: ``(state, hyper, frozen) -> (state, metrics, finite_flags)``."""

    def step(state, hyper, frozen):
        new, metrics = jax.vmap(chunk)(state, hyper)
        flags = finite_flags(new, metrics)
        live = jnp.stack(list(flags.values())).all(axis=0) & ~frozen

        def keep(n, o):
            return jnp.where(live.reshape((-1,) + (1,) * (n.ndim - 1)), n, o)

        return jax.tree.map(keep, new, state), metrics, flags

    return step


def _unchecked(chunk):
    """``chunk`` over every row as it comes, with ``_frozen_on_divergence``'s signature and no
    flags (nothing is frozen)."""

    def step(state, hyper, frozen):
        del frozen
        return *jax.vmap(chunk)(state, hyper), {}

    return step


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
    shapes). ``row_names`` name rows in ``diverged`` and the non-finite error (default
    ``row <i>``); ``check`` False runs every row as it comes and leaves non-finite values to
    the caller (tuning fails such trials one by one).
    """
    rows = row_names or [f"row {i}" for i in range(len(keys))]
    t0 = time.perf_counter()
    state = jax.block_until_ready(init_batch(trainer, keys, hyper))
    done = 0
    if restore is not None:
        done, state = restore(state)
    body = (_frozen_on_divergence if check else _unchecked)(trainer.chunk)
    step = jax.jit(body, donate_argnums=0)
    mesh = parallel.device_mesh()
    if mesh is not None:  # spread the env batch (and replay buffer) over every device
        shardings = parallel.state_shardings(state, trainer.cfg.num_envs, mesh)
        state = parallel.place(state, shardings)
        replicated = parallel.replicated(mesh)
        step = jax.jit(body, donate_argnums=0, out_shardings=(shardings, replicated, replicated))
    frozen = np.zeros(len(keys), dtype=bool)
    compile_s = None
    if done < chunks:  # compiled ahead of the first chunk, so chunk times are run times
        tc = time.perf_counter()
        step = step.lower(state, hyper, frozen).compile()
        compile_s = time.perf_counter() - tc
    diverged = {}
    for c in range(done, chunks):
        tc = time.perf_counter()
        state, metrics, flags = step(state, hyper, frozen)
        metrics, flags = jax.device_get((metrics, flags))
        env_steps = (c + 1) * trainer.steps_per_chunk
        new = newly_diverged(flags, frozen, rows, env_steps)
        if new:
            diverged |= new
            frozen = frozen | np.isin(rows, list(new))
            if frozen.all():
                first = next(iter(diverged))
                raise NonFiniteError(f"{first}: {diverged[first]}")
        if frozen.any():
            metrics = {k: np.where(frozen, np.nan, np.asarray(v).T).T for k, v in metrics.items()}
        done = c + 1
        update = Chunk(done, env_steps, metrics, time.perf_counter() - tc, state, new)
        if progress_fn is not None:
            progress_fn(update)
        if checkpoint_fn is not None:
            checkpoint_fn(done, state)
        if should_stop is not None and should_stop(update):
            break
    return Result(state, done, compile_s, time.perf_counter() - t0, diverged)


def evaluator(trainer, env_name: str, env_kwargs: dict, episodes: int) -> Evaluator:
    """``evaluator(states) -> Rollouts``: the study's evaluation of every row at once, compiled
    once (benchmarks evaluate after every chunk)."""
    return Evaluator(study_env(env_name, env_kwargs), trainer.act, episodes)


def evaluate(trainer, states, env_name: str, env_kwargs: dict, episodes: int) -> list[dict]:
    """The study's metrics of each row of ``states``: ``episodes`` deterministic episodes
    scored with ``STUDY_REWARD`` on the goals of ``EVAL_SEED`` (as ``mjx-reach eval``)."""
    return evaluator(trainer, env_name, env_kwargs, episodes)(states).metrics()
