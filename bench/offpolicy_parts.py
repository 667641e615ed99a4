"""What one training iteration of a study off-policy cell costs, part by part (issue 30: the
off-policy cells dominate the study's CPU time).

For each cell, its pinned study settings with the committed tuned values
(``docs/results/<cell>/tune.json``, untuned when there is none) at the study's 10 rows in one
vmapped program: milliseconds per call of the env-step collection, one critic step, one actor
step (with its batch draw and the target networks' update) and one whole iteration
(``collect_steps`` env steps, ``grad_steps`` critic steps, every ``policy_delay``-th followed by
an actor step), each the best of ``--repeats`` timed scans of ``--calls`` calls after a warm-up.
``--rounds`` repeats the cells in turn, so a loaded machine's drift shows as spread; a before /
after comparison runs this script at both commits, alternately.

    python bench/offpolicy_parts.py td3_env1 sac_env2 --out docs/bench/offpolicy_parts_cpu.json

``--family mjx`` times the mjx cells instead (the bundled settings; on a CPU its profile), and
``--buffer-size`` overrides the cells' replay size: an iteration should cost the same at 50k and
500k transitions (a buffer copied at every iteration costs in proportion to its size).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from train import algos, study  # noqa: E402
from train.common import init_batch, make_env  # noqa: E402
from train.config import apply, validate  # noqa: E402
from train.study import device, git_commit, machine  # noqa: E402

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results"
OFF_POLICY = ("ddpg", "sac", "sac_her", "td3", "td3_her")


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("cells", nargs="+", help="study cells, e.g. td3_env1 sac_her_env2")
    p.add_argument("--rows", type=int, default=10, help="seeds in the program (the study's 10)")
    p.add_argument("--calls", type=int, default=200, help="calls per timed scan")
    p.add_argument("--repeats", type=int, default=3, help="timed scans per part (best kept)")
    p.add_argument("--rounds", type=int, default=1, help="passes over the cells")
    p.add_argument("--family", choices=("study", "mjx"), default="study", help="whose cells")
    p.add_argument("--buffer-size", type=int, help="replay transitions (default: the cell's)")
    p.add_argument("--out", type=Path, help="JSON file of the results")
    return p.parse_args(argv)


def study_trainer(name: str, family: str = "study", buffer_size: int | None = None):
    """The cell's trainer and config: the study's pinned file and committed tuned values, or
    (``mjx``) the bundled settings and their budget; ``buffer_size`` replaces the cell's."""
    cells = {c.name: c for c in study.all_cells()}
    if name not in cells or cells[name].algo not in OFF_POLICY:
        off = sorted(n for n, c in cells.items() if c.algo in OFF_POLICY)
        raise SystemExit(f"{name!r} is not an off-policy study cell; those are: {', '.join(off)}")
    cell = cells[name]
    flags = {"seeds": 1, "seed": 0, "run": name, "runs_dir": "runs/bench"}
    if family == "mjx":
        tuned = {}
        run, cfg = study.MJX.resolve(cell, tuned, {**flags, "total_steps": None})
    else:
        tune = RESULTS / name / "tune.json"
        tuned = json.loads(tune.read_text())["best_params"] if tune.is_file() else {}
        run, cfg = study.STUDY.resolve(cell, tuned, {**flags, "total_steps": study.FULL.steps})
    if buffer_size is not None:
        cfg = validate(apply(cfg, {"buffer_size": buffer_size}, "--buffer-size"))
    trainer = algos.get(cell.algo).load()(make_env(run.env, run.env_kwargs()), cfg)
    return trainer, cfg, tuned, run.total_steps


def scanned(step, calls: int):
    """``jit(vmap(state, hyper -> state after calls × step))``."""

    def many(state, hyper):
        return jax.lax.scan(lambda s, _: (step(s, hyper), None), state, None, length=calls)[0]

    return jax.jit(jax.vmap(many))


def best_ms(fn, state, hyper, calls: int, repeats: int) -> tuple[float, object]:
    """Best ms per call over ``repeats`` timed runs (after one compiling run) and its output."""
    out = jax.block_until_ready(fn(state, hyper))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(state, hyper))
        times.append(time.perf_counter() - t0)
    return 1e3 * min(times) / calls, out


def measure(name: str, rows: int, calls: int, repeats: int, family="study", buffer_size=None):
    trainer, cfg, tuned, total_steps = study_trainer(name, family, buffer_size)
    hyper = jax.tree.map(lambda x: jnp.broadcast_to(x, (rows,)), cfg.hyper())
    state = init_batch(trainer, jnp.stack([jax.random.PRNGKey(s) for s in range(rows)]), hyper)

    def actor_step(s, h):
        return trainer._actor_step(s, trainer._sample(s, s.key, h), h)[0]

    parts = {
        "collect": lambda s, h: trainer._collect(s, h)[0],
        "critic_step": lambda s, h: trainer._critic_step(s, h)[0],
        "actor_step": actor_step,
        "iteration": lambda s, h: trainer._iteration(s, h)[0],
    }
    ms = {}
    for part, step in parts.items():
        ms[part], out = best_ms(scanned(step, calls), state, hyper, calls, repeats)
        if part == "collect":  # the updates then sample a buffer that holds transitions
            state = out
    iterations = total_steps / cfg.steps_per_iteration
    return {
        "cell": name,
        "rows": rows,
        "ms_per_call": {k: round(v, 3) for k, v in ms.items()},
        "iteration": {
            "collect_steps": cfg.collect_steps,
            "num_envs": cfg.num_envs,
            "grad_steps": cfg.grad_steps,
            "policy_delay": cfg.policy_delay,
            "batch_size": cfg.batch_size,
            "hidden": list(cfg.hidden),
            "buffer_size": cfg.buffer_size,
        },
        "family": family,
        "ms_per_gradient_step": round(ms["iteration"] / cfg.grad_steps, 3),
        # the train phase's updates alone (10 rows, no compile, evaluation or checkpoints)
        "projected_train_s": round(ms["iteration"] * iterations / 1e3, 1),
        "total_steps": total_steps,
        "tuned": tuned,
    }


def main(argv=None) -> int:
    args = parse_args(argv)
    rounds = []
    for r in range(args.rounds):
        for name in args.cells:
            row = measure(name, args.rows, args.calls, args.repeats, args.family, args.buffer_size)
            row = {"round": r, **row}
            rounds.append(row)
            print(json.dumps({k: row[k] for k in ("round", "cell", "ms_per_call")}), flush=True)
    summary = {}
    for name in args.cells:
        its = [x["ms_per_call"]["iteration"] for x in rounds if x["cell"] == name]
        summary[name] = {"iteration_ms_median": round(statistics.median(its), 3), "rounds": its}
    record = {
        "commit": git_commit(),
        "device": device(),
        "machine": machine(),
        "jax": jax.__version__,
        "args": {k: str(v) for k, v in vars(args).items()},
        "summary": summary,
        "rows": rounds,
    }
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(record, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
