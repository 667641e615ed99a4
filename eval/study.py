"""The study's published results and its protocol's statistics, as data and functions.

The numbers are the study's Tables 1–2 as printed (``eval/study_tables.csv``: return, train wall
time per seed, SR and RT at 50/20/10/5 mm, for Env1–Env4, the random policy included).
``STUDY[env][algorithm]`` holds ``return``, ``success_<X>mm`` and ``train_wall_s`` for Env1/Env2
(``None`` for the random policy, which is not trained); ``paper_row`` gives a whole printed row,
reach times and the random row's printed train time included.

``study_reach_times`` is the reach time as the study's scripts computed it, beside ours
(``hardware.metrics.episode_metrics``); ``bootstrap_ci`` and ``seed_stats`` are the statistics
over seeds of the study's report.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

ENV1 = "WidowxReach-Fixed-v0"
ENV2 = "WidowxReach-Random-v0"
ENV_LABELS = {ENV1: "Env1 (fixed goal)", ENV2: "Env2 (random goal)"}
TABLES = Path(__file__).with_name("study_tables.csv")
"""The study's Tables 1–2 as printed (the product's own copy)."""

COLUMNS = ("return", "success_50mm", "success_20mm", "success_10mm", "success_5mm", "train_wall_s")
RADII = ("50mm", "20mm", "10mm", "5mm")

ALGORITHM_NAMES = {
    "a2c": "A2C",
    "acktr": "ACKTR",
    "ddpg": "DDPG",
    "ppo": "PPO",
    "sac": "SAC",
    "td3": "TD3",
    "trpo": "TRPO",
    "sac_her": "SAC+HER",
    "td3_her": "TD3+HER",
    "random": "random",
}
"""Our algorithm names -> the study's row names."""
_PRINTED = {"SAC + HER": "SAC+HER", "TD3 + HER": "TD3+HER", "Random policy": "random"}
_ENVS = {"Env1": ENV1, "Env2": ENV2}


def _number(text: str) -> float | None:
    return None if text.strip() == "N/A" else float(text)


def _load() -> dict[str, dict[str, dict]]:
    """Every printed row, ``{env label: {row name: {our key: value}}}`` (N/A -> None)."""
    with open(TABLES, newline="") as f:
        rows = list(csv.DictReader(line for line in f if not line.startswith("#")))
    out: dict[str, dict[str, dict]] = {}
    for r in rows:
        name = _PRINTED.get(r["algorithm"], r["algorithm"])
        row = {"return": _number(r["return"]), "train_wall_s": _number(r["train_walltime_s"])}
        for radius in RADII:
            mm = radius.removesuffix("mm")
            row[f"success_{radius}"] = _number(r[f"sr{mm}"])
            row[f"reach_time_{radius}"] = _number(r[f"rt{mm}"])
        out.setdefault(r["env"], {})[name] = row
    return out


PAPER = _load()
"""The printed rows by the study's env label (Env1…Env4) and row name."""

STUDY: dict[str, dict[str, dict]] = {
    env: {
        name: {
            **{k: row[k] for k in COLUMNS},
            "train_wall_s": None if name == "random" else row["train_wall_s"],
        }
        for name, row in PAPER[label].items()
    }
    for label, env in _ENVS.items()
}


def paper_row(env: str, algorithm: str) -> dict | None:
    """The study's printed row for our env name and algorithm name (``None``: no such row)."""
    label = {v: k for k, v in _ENVS.items()}[env]
    return PAPER[label].get(study_name(algorithm))


def study_name(algorithm: str) -> str:
    """The study's row name for one of our algorithm names, JAX or SB3 (``sb3_td3`` -> TD3);
    the name itself when the study has no such row."""
    return ALGORITHM_NAMES.get(algorithm.removeprefix("sb3_"), algorithm)


def study_reach_times(distances, lengths, thresholds=(0.05, 0.02, 0.01, 0.005)) -> dict:
    """Reach time as the study's evaluation script reported it: the 0-based index of the first
    step at which the distance is ≤ X in the **last** successful episode only (its loop kept
    one value, overwritten episode by episode), NaN when none succeeded. Ours
    (``episode_metrics``) is 1-based and averages every successful episode."""
    d = np.asarray(distances, dtype=np.float64)
    lengths = np.asarray(lengths, dtype=int)
    final = d[np.arange(len(d)), lengths - 1]
    valid = np.arange(d.shape[1])[None, :] < lengths[:, None]
    out = {}
    for t in thresholds:
        key = f"reach_time_study_{t * 1000:g}mm"
        hits = np.flatnonzero(final <= t)
        if not hits.size:
            out[key] = float("nan")
            continue
        last = hits[-1]
        out[key] = float(np.argmax((d[last] <= t) & valid[last]))
    return out


def bootstrap_ci(values, level: float = 0.95, resamples: int = 10_000, seed: int = 0):
    """Percentile bootstrap confidence interval of the mean over ``values`` (seeds), NaNs left
    out; ``(nan, nan)`` for fewer than two values. Seeded: a report rebuilds identically."""
    x = np.asarray([v for v in values if v is not None and np.isfinite(v)], dtype=np.float64)
    if x.size < 2:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1)
    tail = (1.0 - level) / 2.0
    return float(np.quantile(means, tail)), float(np.quantile(means, 1.0 - tail))


def seeds_label(record: dict) -> str:
    """A cell's seed count from its ``eval.json``, and how many diverged (NaN/inf in training:
    frozen at their last finite state and evaluated there)."""
    n, diverged = len(record["seeds"]), record.get("diverged", {})
    return f"{n} ({len(diverged)} diverged)" if diverged else str(n)


def seed_stats(values) -> dict:
    """Mean, sample std (ddof = 1) and 95 % bootstrap CI over seeds (NaNs left out): the
    statistics of every table cell of the study's report."""
    x = np.asarray([v for v in values if v is not None and np.isfinite(v)], dtype=np.float64)
    low, high = bootstrap_ci(x)
    return {
        "n": int(x.size),
        "mean": float(x.mean()) if x.size else float("nan"),
        "std": float(x.std(ddof=1)) if x.size > 1 else float("nan"),
        "ci_low": low,
        "ci_high": high,
    }


def covered_s(spans) -> float:
    """Seconds covered by at least one of the ``(start, end)`` spans (their union's length):
    work run side by side counts once, the gaps between sessions not at all."""
    covered, reach = 0.0, float("-inf")
    for start, end in sorted(spans):
        if end > reach:
            covered += end - max(start, reach)
            reach = end
    return covered
