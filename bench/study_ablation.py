"""A study cell trained again with some of its tuned values replaced, evaluated as the study
evaluates (``train.study``: same seeds, steps, settings file and goals), beside the committed
cell: does one of the protocol's choices explain a cell's result?

For example the 10,000-step tuning's learning rate against SB2's default on ``td3_env1``:

    python bench/study_ablation.py td3_env1 --set actor_lr=3e-4 --set critic_lr=3e-4 \\
        --out docs/results/ablation/td3_env1_lr3e-4.json

The run lives in ``--work`` and resumes from its checkpoint when cut off; the JSON holds the
per-seed metrics of both evaluation modes, their seed statistics and the committed cell's.
Under ``docs/results/ablation/`` the study page shows it beside the cell
(``mjx-reach study --report-only``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from eval.study import seed_stats  # noqa: E402
from mjx_reach.errors import ConfigError  # noqa: E402
from train import study  # noqa: E402
from train.config import parse_set  # noqa: E402

METRICS = ("return", "final_distance", "success_50mm", "success_20mm", "success_5mm")


def summarise(per_seed: dict) -> dict:
    return {m: seed_stats([row[m] for row in per_seed.values()]) for m in METRICS}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("cell", help="a study cell, e.g. td3_env1")
    p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--seeds", type=int, default=study.FULL.seeds)
    p.add_argument("--steps", type=int, default=study.FULL.steps)
    p.add_argument("--episodes", type=int, default=study.FULL.episodes)
    p.add_argument("--results", type=Path, default=study.FULL_RESULTS)
    p.add_argument("--work", type=Path, default=Path("runs/bench/ablation"))
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)

    cells = {c.name: c for c in study.all_cells()}
    if args.cell not in cells:
        raise SystemExit(f"unknown study cell {args.cell!r}; the cells: {', '.join(cells)}")
    try:
        overrides = parse_set(args.sets)
    except ConfigError as e:
        raise SystemExit(f"bench/study_ablation.py: {e}") from None
    cell = cells[args.cell]
    committed = args.results / cell.name
    tuned = json.loads((committed / "tune.json").read_text())["best_params"]
    values = {**tuned, **overrides}
    name = "_".join([cell.name, *(f"{k}{v}" for k, v in overrides.items())])

    try:
        scale, _ = study.STUDY.scale(seeds=args.seeds, steps=args.steps, episodes=args.episodes)
    except ConfigError as e:
        raise SystemExit(f"bench/study_ablation.py: {e}") from None
    command = " ".join(["python", "bench/study_ablation.py", *sys.argv[1:]])
    # the study's own training of a cell (a checkpointed, unfinished run resumes)
    job = study.Study(scale, args.work / name, args.results, command)
    t0 = time.perf_counter()
    run, cfg = study.train_cell(job, cell, values)
    train_s = time.perf_counter() - t0
    run_dir = job.work / cell.name
    modes = study.STUDY.modes(cell)
    evals = study.evaluate_cell(run_dir, run, cfg, args.episodes, modes)
    before = json.loads((committed / "eval.json").read_text())
    out = {
        "cell": cell.name,
        "overrides": overrides,
        "values": values,
        "command": command,
        "commit": job.code,
        "machine": study.machine(),
        "device": study.device(),
        "seeds": scale.seeds,
        "steps": scale.steps,
        "episodes": scale.episodes,
        "train_s": round(train_s, 1),
        "primary_mode": modes[0],
        "ablation": {m: {"per_seed": evals[m], "stats": summarise(evals[m])} for m in evals},
        "committed": {m: summarise(before[m]) for m in evals if m in before},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1, allow_nan=True) + "\n")
    for m in (modes[0], "random"):
        a, b = out["ablation"][m]["stats"], out["committed"].get(m, {})
        for metric in ("return", "success_20mm", "success_5mm"):
            was = b.get(metric, {}).get("mean", float("nan"))
            print(f"{m:>13} {metric:>13}: {a[metric]['mean']:8.3f} (committed {was:8.3f})")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
