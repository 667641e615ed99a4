"""1 seed against N seeds in one program, per algorithm, at the bundled settings (issue 32: on
the CPU, 10 seeds ≤ 3x one seed's wall time; on a GPU ≤ 1.5x).

For each algorithm, in one process, the bundled settings as ``mjx-reach train`` resolves them
(the CPU profile on a CPU) are trained through ``train.loop.train`` with 1 row and with N
rows, alternately, ``--chunks`` chunks each (``--repeats`` times), so both sizes see the same
machine load. Per size: compile time, the median chunk time and the projected wall of the
bundled budget (compile + chunks × median chunk, evaluation excluded); the ratio N/1 of the
projected walls and of the chunk times.

    python bench/seed_scaling.py --algos ppo td3_her --env WidowxReach-Random-v0 \\
        --out docs/bench/seed_scaling_cpu.json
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

from train import algos, loop  # noqa: E402
from train.common import make_env  # noqa: E402
from train.runner import resolve_run  # noqa: E402
from train.study import device, machine  # noqa: E402


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    jax_algos = [name for name, a in algos.ALGOS.items() if a.is_jax]
    p.add_argument("--algos", nargs="+", default=jax_algos, choices=jax_algos)
    p.add_argument("--env", default="WidowxReach-Random-v0")
    p.add_argument("--seeds", type=int, default=10, help="rows of the batched program")
    p.add_argument("--chunks", type=int, default=3, help="timed chunks per size and repeat")
    p.add_argument("--repeats", type=int, default=2, help="alternations of the two sizes")
    p.add_argument("--set", action="append", default=[], help="KEY=VALUE on both sizes")
    p.add_argument("--out", type=Path, help="JSON file of the results")
    return p.parse_args(argv)


def measure(algo: str, env: str, rows: int, chunks: int, sets: list[str]) -> dict:
    """Compile time and chunk times of ``rows`` seeds of ``algo`` at the bundled settings."""
    run, cfg = resolve_run(algo=algo, env=env, seeds=rows, sets=sets)
    cfg = cfg.with_budget(run.total_steps)
    trainer = algos.get(algo).load()(make_env(run.env, run.env_kwargs()), cfg)
    hyper = jax.tree.map(lambda x: jnp.broadcast_to(x, (rows,)), cfg.hyper())
    keys = jnp.stack([jax.random.PRNGKey(s) for s in range(rows)])
    times: list[float] = []
    t0 = time.perf_counter()
    result = loop.train(trainer, hyper, keys, chunks, progress_fn=lambda c: times.append(c.seconds))
    return {
        "compile_s": result.compile_s,
        "init_s": result.wall_s - result.compile_s - sum(times),
        "wall_s": time.perf_counter() - t0,
        "chunk_s": times,
        "budget_chunks": loop.num_chunks(trainer, run.total_steps),
        "steps_per_chunk": trainer.steps_per_chunk,
    }


def summarise(one: list[dict], many: list[dict]) -> dict:
    """Median chunk time, compile time and the projected bundled-budget wall of each size, and
    the ratios of many rows over one."""

    def size(runs):
        chunk = statistics.median(t for r in runs for t in r["chunk_s"][1:] or r["chunk_s"])
        compile_s = statistics.median(r["compile_s"] for r in runs)
        wall = compile_s + runs[0]["budget_chunks"] * chunk
        return {"chunk_s": chunk, "compile_s": compile_s, "projected_wall_s": wall}

    a, b = size(one), size(many)
    return {
        "one": a,
        "many": b,
        "chunk_ratio": b["chunk_s"] / a["chunk_s"],
        "wall_ratio": b["projected_wall_s"] / a["projected_wall_s"],
    }


def main(argv=None) -> int:
    args = parse_args(argv)
    out = {"machine": machine(), "device": device(), "env": args.env, "seeds": args.seeds}
    out["jax"] = jax.__version__
    out["results"] = {}
    for algo in args.algos:
        one, many = [], []
        for _ in range(args.repeats):
            one.append(measure(algo, args.env, 1, args.chunks, args.set))
            many.append(measure(algo, args.env, args.seeds, args.chunks, args.set))
        s = summarise(one, many)
        s["runs"] = {"one": one, "many": many}
        out["results"][algo] = s
        print(
            f"{algo}: 1 seed {s['one']['projected_wall_s']:.0f} s, {args.seeds} seeds "
            f"{s['many']['projected_wall_s']:.0f} s (projected, compile included): "
            f"{s['wall_ratio']:.1f}x; chunk {s['chunk_ratio']:.1f}x",
            flush=True,
        )
        if args.out:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
