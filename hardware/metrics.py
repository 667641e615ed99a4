"""The study's evaluation metrics (docs/reference.md#metrics) from distance traces, in NumPy.

Simulator evaluation and the real-arm runner both call these, so Env1–Env4 rows are computed
the same way. A trace holds the distance after each step of an episode; index ``t`` (0-based)
is the ``t+1``-th step.
"""

from __future__ import annotations

import warnings

import numpy as np

from hardware import widowx

THRESHOLDS = widowx.SUCCESS_THRESHOLDS


def threshold_key(threshold: float) -> str:
    """Metric suffix of a radius in metres: 0.05 -> '50mm', 0.0005 -> '0.5mm'."""
    return f"{threshold * 1000.0:g}mm"


def episode_metrics(distances, lengths=None, returns=None, thresholds=THRESHOLDS) -> dict:
    """Return, success ratio and reach time at each radius over a batch of episodes.

    ``distances``: (episodes, steps) per-step distances; entries at or past an episode's
    ``length`` (early termination) are ignored. Success at X: the **final** step's distance is
    ≤ X. Reach time at X: the step number (1-based) at which the distance first fell to ≤ X,
    averaged over every successful episode (not only the last one, as the study's code did);
    NaN when no episode succeeded.
    """
    d = np.asarray(distances, dtype=np.float64)
    if d.ndim != 2 or d.shape[1] == 0:
        raise ValueError(f"distances must be (episodes, steps), got shape {d.shape}")
    n, steps = d.shape
    lengths = np.full(n, steps) if lengths is None else np.asarray(lengths, dtype=int)
    if np.any(lengths < 1) or np.any(lengths > steps):
        raise ValueError("episode lengths must lie in [1, steps]")
    valid = np.arange(steps)[None, :] < lengths[:, None]
    final = d[np.arange(n), lengths - 1]
    out: dict[str, float] = {"episodes": float(n), "final_distance": float(final.mean())}
    if returns is not None:
        out["return"] = float(np.mean(returns))
    for t in thresholds:
        key = threshold_key(t)
        success = final <= t
        within = (d <= t) & valid
        first = np.argmax(within, axis=1) + 1
        out[f"success_{key}"] = float(success.mean())
        out[f"reach_time_{key}"] = float(first[success].mean()) if success.any() else float("nan")
    return out


def over_seeds(per_seed: dict) -> tuple[dict, dict]:
    """Mean and standard deviation over seeds of each metric, NaN-aware (a reach time is NaN
    where no episode succeeded; one that is NaN for every seed stays NaN, silently)."""
    keys = next(iter(per_seed.values())).keys()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        values = {k: np.array([m[k] for m in per_seed.values()], dtype=float) for k in keys}
        mean = {k: float(np.nanmean(v)) for k, v in values.items()}
        std = {k: float(np.nanstd(v)) for k, v in values.items()}
    return mean, std
