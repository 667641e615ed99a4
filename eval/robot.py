"""The study's Env3/Env4 rows: the best seed of a run, and tables from the robot runner's logs.

The study ran one agent per algorithm on the real arm: the seed with the best evaluation
return. ``best_seed`` applies that rule to a run's ``summary.json``; ``mjx-reach best RUN``
prints the seed and its policy file, the one to copy to the robot PC. After
``mjx-reach-robot run POLICY --goal fixed|random --episodes N --log DIR`` (``metrics.json`` in
``DIR``), ``robot_markdown([DIR, ...])`` writes Table 3 (Env3, fixed goal) and Table 4 (Env4,
random goal) in the layout of Tables 1 and 2 (``eval.report``): one row per algorithm, mean ±
std where several logs hold the same algorithm.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from eval.report import COLUMNS, Row, markdown_table, row_cells

ROBOT_ENVS = {"fixed": "Env3 — real arm, fixed goal", "random": "Env4 — real arm, random goal"}


class RobotLogError(ValueError):
    """A run or robot log directory that cannot give a row; the message says what to do."""


def best_seed(run_dir) -> dict:
    """``{"seed", "return", "policy"}`` of the seed with the highest evaluation return."""
    run_dir = Path(run_dir)
    path = run_dir / "summary.json"
    if not path.is_file():
        raise RobotLogError(f"no summary.json in {run_dir}: is it a finished run directory?")
    evals = json.loads(path.read_text()).get("eval") or {}
    scored = {
        int(k): v["return"]
        for k, v in evals.items()
        if isinstance(v, dict) and _finite(v.get("return"))
    }
    if not scored:
        raise RobotLogError(f"{path} holds no per-seed evaluation returns: evaluate the run")
    seed = max(scored, key=lambda k: (scored[k], -k))  # ties: the lowest seed
    policy = run_dir / f"seed_{seed}" / "policy.npz"
    if not policy.is_file():
        raise RobotLogError(f"the best seed {seed} of {run_dir} has no policy file at {policy}")
    return {"seed": seed, "return": scored[seed], "policy": str(policy)}


def _finite(value) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)


def read_log(log_dir) -> dict:
    """The runner's ``metrics.json`` of one robot log directory."""
    path = Path(log_dir) / "metrics.json"
    if not path.is_file():
        raise RobotLogError(
            f"no metrics.json in {log_dir}: pass the --log directory of mjx-reach-robot run"
        )
    data = json.loads(path.read_text())
    if data.get("goal") not in ROBOT_ENVS:
        raise RobotLogError(f"{path} has goal {data.get('goal')!r}, not fixed or random")
    return data


def robot_rows(log_dirs) -> list[Row]:
    """One row per (goal, algorithm): mean ± std over the logs that share them."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for log_dir in log_dirs:
        data = read_log(log_dir)
        groups.setdefault((data["goal"], str(data.get("algorithm"))), []).append(data)
    rows = []
    for (goal, algorithm), logs in sorted(groups.items()):
        mean, std = {}, {}
        for key, _ in COLUMNS:
            values = [d[key] for d in logs if _finite(d.get(key))]
            if values:
                mean[key] = float(np.mean(values))
                std[key] = float(np.std(values)) if len(values) > 1 else None
        seeds = [d.get("seed") for d in logs]
        rows.append(Row(ROBOT_ENVS[goal], algorithm, algorithm, "robot", seeds, mean, std))
    return rows


def robot_markdown(log_dirs, first_table: int = 3) -> str:
    """Tables 3 and 4 (whichever the logs hold) in the Table 1/2 layout."""
    rows = robot_rows(log_dirs)
    parts = []
    for i, env in enumerate(e for e in ROBOT_ENVS.values() if any(r.env == e for r in rows)):
        env_rows = [r for r in rows if r.env == env]
        body = [[r.label, ", ".join(str(s) for s in r.seeds)] + row_cells(r) for r in env_rows]
        episodes = "episodes on the arm"
        parts.append(f"### Table {first_table + i} — {env} ({episodes})\n\n")
        parts.append(markdown_table(["Algorithm", "Seed"] + [h for _, h in COLUMNS], body))
        parts.append("\n")
    return "".join(parts)


def append_robot_tables(results_md, log_dirs) -> Path:
    """Add Tables 3/4 to a report's ``results.md`` (``mjx-reach report --robot-logs``)."""
    path = Path(results_md)
    text = path.read_text() if path.is_file() else ""
    path.write_text(text + "\n## The real arm\n\n" + robot_markdown(log_dirs))
    return path
