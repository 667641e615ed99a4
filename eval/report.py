"""The study's tables and learning curves for a set of runs, and the MJX → PyBullet transfer.

``make_report(run_dirs, out)`` evaluates every run's policy files on MJX (and on PyBullet for
the transfer table), then writes to ``out``:

* ``results.md`` / ``results.csv`` / ``results.tex`` — Table 1 (Env1) and Table 2 (Env2): rows
  algorithm (the random policy last), columns return, train wall time, success ratio and reach
  time at every success radius, as mean ± std over seeds; beside them the study's numbers;
* ``curves_env<k>.png`` — every algorithm's learning curves on one env, and
  ``curves_<algorithm>.png`` — Env1 against Env2 for one algorithm: mean ± std over seeds of a
  centred rolling mean of each seed's ``curve.csv`` (window in the title, see
  ``smoothing_window``; the first and last points are the logged rows), with the plotted
  numbers beside each image in ``curves_<name>.csv``;
* ``transfer.csv`` (and a section of ``results.md``) — each run on MJX beside PyBullet.
"""

from __future__ import annotations

import contextlib
import csv
import math
import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eval.evaluate import EvalError, EvalResult, evaluate_run, load_run, policy_run
from eval.rollout import EVAL_SEED
from eval.study import COLUMNS as STUDY_COLUMNS
from eval.study import ENV_LABELS, STUDY, study_name
from hardware.metrics import THRESHOLDS, over_seeds, threshold_key
from mjx_reach.rundir import run_path, writer

ROLLING = 50
STUDY_RETURN = "study return (−d² per step, whatever reward the run trained on)"
CURVE_METRICS = (("return", "episode return"), ("success_20mm", "success ratio @ 20 mm"))
TRANSFER_METRICS = (
    "return",
    "final_distance",
    "success_50mm",
    "success_20mm",
    "success_10mm",
    "success_5mm",
)


def _columns() -> list[tuple[str, str]]:
    """(metric key, header) of the Table 1/2 layout."""
    keys = [threshold_key(t) for t in THRESHOLDS]
    return (
        [("return", "Return"), ("train_wall_s", "Train s")]
        + [(f"success_{k}", f"SR@{k}") for k in keys]
        + [(f"reach_time_{k}", f"RT@{k}") for k in keys]
    )


COLUMNS = _columns()


@dataclass
class Row:
    """One table row: an algorithm's (or the random policy's) metrics on one env."""

    env: str
    label: str
    algorithm: str
    run: str
    seeds: list[int]
    mean: dict
    std: dict


def _digits(key: str) -> int:
    if key.endswith("_s"):
        return 0
    if key.startswith("reach_time"):
        return 1
    return {"return": 3, "final_distance": 4}.get(key, 2)


def cell(mean: float | None, std: float | None, key: str) -> str:
    """``mean ± std`` rounded for the metric; ``–`` for missing or NaN values."""
    if mean is None or not math.isfinite(mean):
        return "–"
    d = _digits(key)
    if std is None or not math.isfinite(std):
        return f"{mean:.{d}f}"
    return f"{mean:.{d}f} ± {std:.{d}f}"


def row_cells(row: Row) -> list[str]:
    """A row's cells in the Table 1/2 column order."""
    return [cell(row.mean.get(k), row.std.get(k), k) for k, _ in COLUMNS]


def markdown_table(headers: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows]) + "\n"


def _train_wall(result: EvalResult) -> list[float]:
    """Per-seed training wall time from the policy files (``summary.json`` as fallback)."""
    walls = [p.meta.get("metrics", {}).get("train_wall_s") for p in result.run.policies]
    if None in walls:
        whole = result.run.summary.get("train_wall_s")
        return [] if whole is None else [float(whole)] * len(walls)
    return [float(w) for w in walls]


def policy_row(result: EvalResult, label: str | None = None) -> Row:
    mean, std = over_seeds(result.per_seed)
    walls = _train_wall(result)
    mean["train_wall_s"] = float(np.mean(walls)) if walls else float("nan")
    std["train_wall_s"] = float(np.std(walls)) if walls else float("nan")
    run = result.run
    return Row(run.env["name"], label or run.label, run.algorithm, run.name, run.seeds, mean, std)


def random_row(result: EvalResult) -> Row:
    mean, std = over_seeds(result.random)
    run = result.run
    return Row(run.env["name"], "random", "random", run.name, run.seeds, mean, std)


def table_rows(results: list[EvalResult]) -> list[Row]:
    """Rows grouped by env (Env1, Env2, then others); each env's random row last."""
    keys = [(r.run.env["name"], r.run.label) for r in results]
    rows, randoms = [], {}
    for result, key in zip(results, keys, strict=True):
        clash = keys.count(key) > 1  # two runs of one algorithm on one env: name the runs
        rows.append(policy_row(result, f"{key[1]} ({result.run.name})" if clash else None))
        randoms.setdefault(result.run.env["name"], random_row(result))
    rows += list(randoms.values())
    order = {env: i for i, env in enumerate(ENV_LABELS)}
    return sorted(rows, key=lambda r: (order.get(r.env, len(order)), r.label == "random"))


def env_label(env: str) -> str:
    return ENV_LABELS.get(env, env)


def env_tables(rows: list[Row]) -> dict[str, list[Row]]:
    out: dict[str, list[Row]] = {}
    for row in rows:
        out.setdefault(row.env, []).append(row)
    return out


def results_markdown(rows: list[Row]) -> str:
    """Table 1/2 (one per env) and, beside each, our rows against the study's numbers."""
    parts = []
    for i, (env, env_rows) in enumerate(env_tables(rows).items(), start=1):
        parts.append(f"### Table {i} — {env_label(env)}\n")
        body = [[r.label, str(len(r.seeds))] + row_cells(r) for r in env_rows]
        parts.append(markdown_table(["Algorithm", "Seeds"] + [h for _, h in COLUMNS], body))
        if env in STUDY:
            parts.append(f"\nCompared with the study (ours / study) — {env_label(env)}:\n\n")
            parts.append(study_markdown(env, env_rows))
        parts.append("\n")
    return "".join(parts)


def study_markdown(env: str, rows: list[Row]) -> str:
    """Our mean beside the study's value for each of the study's columns; study-only rows too."""
    keys = STUDY_COLUMNS
    headers = ["Algorithm"] + [dict(COLUMNS).get(k, k) for k in keys]
    body, seen = [], set()
    for r in rows:
        name = study_name(r.algorithm)
        seen.add(name)
        paper = STUDY[env].get(name, {})
        body.append(
            [r.label]
            + [f"{cell(r.mean.get(k), None, k)} / {cell(paper.get(k), None, k)}" for k in keys]
        )
    for name, paper in STUDY[env].items():
        if name not in seen:
            body.append([f"{name} (study only)"] + [f"– / {cell(paper[k], None, k)}" for k in keys])
    return markdown_table(headers, body)


def write_csv(path: Path, rows: list[Row], episodes: int) -> Path:
    keys = [k for k, _ in COLUMNS] + ["final_distance"]
    header = ["env", "algorithm", "label", "run", "seeds", "episodes"]
    header += [f"{k}_{s}" for k in keys for s in ("mean", "std")]
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        for r in rows:
            values = [x for k in keys for x in (r.mean.get(k), r.std.get(k))]
            seeds = " ".join(map(str, r.seeds))
            writer.writerow([r.env, r.algorithm, r.label, r.run, seeds, episodes] + values)
    return path


def _tex(text: str) -> str:
    return re.sub(r"([_%&#$])", r"\\\1", text)


def write_latex(path: Path, rows: list[Row]) -> Path:
    """One booktabs ``table`` per env in the Table 1/2 layout."""
    parts = []
    for i, (env, env_rows) in enumerate(env_tables(rows).items(), start=1):
        spec = "l" + "r" * len(COLUMNS)
        head = " & ".join(["Algorithm"] + [_tex(h) for _, h in COLUMNS]) + r" \\"
        lines = [
            r"\begin{table}[ht]",
            r"\centering",
            r"\resizebox{\textwidth}{!}{%",
            rf"\begin{{tabular}}{{{spec}}}",
            r"\toprule",
            head,
            r"\midrule",
        ]
        for r in env_rows:
            cells = [c.replace(" ± ", r" $\pm$ ") for c in row_cells(r)]
            lines.append(" & ".join([_tex(r.label)] + cells) + r" \\")
        lines += [
            r"\bottomrule",
            r"\end{tabular}}",
            rf"\caption{{Table {i}: {_tex(env_label(env))}, mean $\pm$ std over seeds.}}",
            r"\end{table}",
            "",
        ]
        parts.append("\n".join(lines))
    path.write_text("\n".join(parts))
    return path


# --- learning curves ---------------------------------------------------------------------------


def read_curves(run_dir: Path) -> dict[int, dict[str, np.ndarray]]:
    """Each seed's ``curve.csv`` as columns of floats (seeds without one are left out)."""
    out = {}
    for path in sorted(Path(run_dir).glob("seed_*/curve.csv")):
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
        if rows:
            seed = int(path.parent.name.removeprefix("seed_"))
            out[seed] = {k: np.array([float(r[k] or "nan") for r in rows]) for k in rows[0]}
    return out


def rolling_mean(x: np.ndarray, window: int = ROLLING) -> np.ndarray:
    """Trailing mean over up to ``window`` rows, skipping NaN (rows with no finished episode)."""
    ok = np.isfinite(x)
    sums = np.cumsum(np.where(ok, x, 0.0))
    counts = np.cumsum(ok)

    def lag(a):
        return np.concatenate([np.zeros(window), a])[: len(a)]

    n = counts - lag(counts)
    with np.errstate(invalid="ignore"):
        return np.where(n > 0, (sums - lag(sums)) / np.maximum(n, 1), np.nan)


def curve_stats(curves: dict[int, dict], metric: str):
    """``(env_steps, mean, std)`` over seeds of the rolling mean; rows shared by all seeds."""
    usable = [c for c in curves.values() if metric in c]
    if not usable:
        return None
    n = min(len(c[metric]) for c in usable)
    smooth = np.stack([rolling_mean(c[metric])[:n] for c in usable])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # rows where no seed has a value
        return usable[0]["env_steps"][:n], np.nanmean(smooth, 0), np.nanstd(smooth, 0)


MAX_WINDOW = 51
"""Widest centred window of the report's curves, in logged rows."""


def smoothing_window(rows: int) -> int:
    """Odd width of the centred mean for a curve of ``rows`` rows: about a tenth of the curve
    (so a short run is not averaged into one number), at most ``MAX_WINDOW``; 1 (the logged
    rows themselves) under 30 rows."""
    width = min(MAX_WINDOW, rows // 10)
    return max(1, width - 1 + width % 2)


def centred_mean(x: np.ndarray, window: int) -> np.ndarray:
    """Mean of the finite values within ``window // 2`` rows either side, the half-width
    narrowing at both ends so the first and last points are the first and last rows; NaN
    where no value is finite (rows with no finished episode)."""
    n = len(x)
    i = np.arange(n)
    half = np.minimum(window // 2, np.minimum(i, n - 1 - i))
    ok = np.isfinite(x)
    sums = np.concatenate([[0.0], np.cumsum(np.where(ok, x, 0.0))])
    counts = np.concatenate([[0], np.cumsum(ok)])
    lo, hi = i - half, i + half + 1
    count = counts[hi] - counts[lo]
    with np.errstate(invalid="ignore"):
        return np.where(count > 0, (sums[hi] - sums[lo]) / np.maximum(count, 1), np.nan)


@dataclass(frozen=True)
class CurveSeries:
    """What one line of a curve panel draws: per shared row, the seed mean ± std of each seed's
    centred mean over ``window`` rows."""

    env_steps: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    window: int


def curve_series(curves: dict[int, dict], metric: str) -> CurveSeries | None:
    """The plotted series of ``metric`` over the rows all seeds have logged (None if absent)."""
    usable = [c for c in curves.values() if metric in c]
    if not usable:
        return None
    n = min(len(c[metric]) for c in usable)
    window = smoothing_window(n)
    smooth = np.stack([centred_mean(c[metric][:n], window) for c in usable])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # rows where no seed has a value
        mean, std = np.nanmean(smooth, 0), np.nanstd(smooth, 0)
    return CurveSeries(usable[0]["env_steps"][:n], mean, std, window)


def plot_curves(series: list[tuple[str, dict]], title: str, path: Path) -> Path:
    """One panel per ``CURVE_METRICS`` entry, one mean ± std band per (label, curves); the
    plotted numbers go to ``path`` with a ``.csv`` suffix."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    drawn = [
        (label, metric, line)
        for label, curves in series
        for metric, _ in CURVE_METRICS
        if (line := curve_series(curves, metric)) is not None
    ]
    windows = sorted({line.window for _, _, line in drawn})
    fig, axes = plt.subplots(1, len(CURVE_METRICS), figsize=(11, 4))
    for ax, (metric, name) in zip(axes, CURVE_METRICS, strict=True):
        for label, line_metric, line in drawn:
            if line_metric != metric:
                continue
            shown = label if len(windows) == 1 else f"{label} ({line.window} rows)"
            ax.plot(line.env_steps, line.mean, label=shown)
            ax.fill_between(line.env_steps, line.mean - line.std, line.mean + line.std, alpha=0.25)
        ax.set_xlabel("env steps per seed")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    window = f"{windows[0]} logged rows" if len(windows) == 1 else "rows in the legend"
    fig.suptitle(f"{title}\nmean ± std over seeds of a centred rolling mean over {window}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    write_series_csv(path.with_suffix(".csv"), drawn)
    return path


def write_series_csv(path: Path, drawn: list[tuple[str, str, CurveSeries]]) -> Path:
    """The numbers a curve image draws, one row per (line, metric, logged row)."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["label", "metric", "window", "env_steps", "mean", "std"])
        for label, metric, line in drawn:
            for row in zip(line.env_steps, line.mean, line.std, strict=True):
                w.writerow([label, metric, line.window, *(repr(float(v)) for v in row)])
    return path


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")


def write_curves(results: list[EvalResult], out: Path) -> list[Path]:
    """All algorithms per env, then Env1 against Env2 per algorithm (when both exist)."""
    curves = {r.run.name: read_curves(r.run.path) for r in results}
    by_env: dict[str, list] = {}
    by_label: dict[str, list] = {}
    for r in results:
        if curves[r.run.name]:
            by_env.setdefault(r.run.env["name"], []).append((r.run.label, curves[r.run.name]))
            by_label.setdefault(r.run.label, []).append(
                (env_label(r.run.env["name"]), curves[r.run.name])
            )
    paths = []
    for env, series in by_env.items():
        name = _slug(env_label(env).split(" (")[0])
        paths.append(plot_curves(series, env_label(env), out / f"curves_{name}.png"))
    for label, series in by_label.items():
        if len(series) > 1:
            paths.append(plot_curves(series, label, out / f"curves_{_slug(label)}.png"))
    return paths


# --- transfer ----------------------------------------------------------------------------------


def transfer_rows(pairs: list[tuple[EvalResult, EvalResult]]) -> list[dict]:
    """Per run: each metric's seed mean on MJX, on PyBullet and their difference."""
    rows = []
    for mjx, bullet in pairs:
        a, b = over_seeds(mjx.per_seed)[0], over_seeds(bullet.per_seed)[0]
        row = {"run": mjx.run.name, "label": mjx.run.label, "env": mjx.run.env["name"]}
        for k in TRANSFER_METRICS:
            row.update({f"{k}_mjx": a[k], f"{k}_pybullet": b[k], f"{k}_diff": b[k] - a[k]})
        rows.append(row)
    return rows


def transfer_markdown(rows: list[dict]) -> str:
    names = {**dict(COLUMNS), "final_distance": "final distance (m)"}
    headers = ["Run", "Env"] + [f"{names[k]}: MJX / PyBullet / Δ" for k in TRANSFER_METRICS]
    body = [
        [f"{r['label']} ({r['run']})", env_label(r["env"])]
        + [
            f"{cell(r[k + '_mjx'], None, k)} / {cell(r[k + '_pybullet'], None, k)} / "
            f"{r[k + '_diff']:+.2g}"
            for k in TRANSFER_METRICS
        ]
        for r in rows
    ]
    return markdown_table(headers, body)


def write_transfer_csv(path: Path, rows: list[dict]) -> Path:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path


# --- eval files and the whole report -----------------------------------------------------------


def partial_notes(results: list[EvalResult]) -> list[str]:
    """Partial runs: which configured seeds had no policy file."""
    return [
        f"run {r.run.name}: seed(s) {r.run.missing} have no policy file; reported over the "
        f"{len(r.run.seeds)} seed(s) that do"
        for r in results
        if r.run.missing
    ]


def write_eval(result: EvalResult, out_dir) -> tuple[Path, Path]:
    """``<backend>.csv`` (one row per seed, policy and random) and ``<backend>.md``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = out_dir / f"{result.backend}.csv", out_dir / f"{result.backend}.md"
    keys = list(next(iter(result.per_seed.values())))
    with open(csv_path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["policy", "seed"] + keys)
        for name, group in ((result.run.algorithm, result.per_seed), ("random", result.random)):
            for seed, m in group.items():
                writer.writerow([name, seed] + [m[k] for k in keys])
    rows = [policy_row(result)] + ([random_row(result)] if result.random else [])
    run = result.run
    lines = [
        f"# {run.name} on {result.backend}\n",
        f"{env_label(run.env['name'])}, obs {run.env.get('obs')}, dynamics "
        f"{run.env.get('dynamics')}; {result.episodes} deterministic episodes per seed, "
        f"seeds {run.seeds}; Return is the {STUDY_RETURN}.\n",
    ]
    lines += [f"\n*{n}*\n" for n in partial_notes([result])]
    if "compile_s" in result.timing:
        lines.append(
            f"\nMJX: compile {result.timing['compile_s']:.1f} s, all seeds × episodes in "
            f"{result.timing['run_s']:.2f} s.\n"
        )
    lines.append("\n" + results_markdown(rows))
    md_path.write_text("".join(lines))
    return csv_path, md_path


def evaluate_to_files(
    *,
    run: str | None = None,
    policy: Path | None = None,
    runs_dir: Path = Path("runs"),
    backend: str = "mjx",
    episodes: int = 100,
    env: str | None = None,
    eval_seed: int = EVAL_SEED,
) -> tuple[Path, Path]:
    """``mjx-reach eval``: evaluate run ``run``'s policy files (or the one file ``policy``) and
    write ``write_eval``'s files to its ``eval/`` folder; into a run as its one writer
    (``mjx_reach.rundir``). ``env`` refuses policies trained for another env."""
    run_dir = None if run is None else run_path(runs_dir, run)
    lock = writer(run_dir) if run_dir and run_dir.is_dir() else contextlib.nullcontext()
    with lock:
        if run_dir is not None:
            loaded, out = load_run(run_dir, env=env), run_dir / "eval"
        else:
            loaded, out = policy_run(policy, env=env), policy.parent / "eval"
        result = evaluate_run(loaded, backend, episodes=episodes, eval_seed=eval_seed)
        return write_eval(result, out)


def timing_markdown(results: list[EvalResult]) -> str:
    """Compile and run time of each run's batched MJX evaluation (all seeds, all episodes)."""
    body = [
        [
            r.run.name,
            str(len(r.run.seeds)),
            str(r.episodes),
            f"{r.timing['compile_s']:.1f}",
            f"{r.timing['run_s']:.2f}",
        ]
        for r in results
    ]
    return markdown_table(["Run", "Seeds", "Episodes/seed", "Compile s", "Run s"], body)


def _link(target: Path, md_path: Path) -> str:
    return os.path.relpath(target, md_path.parent).replace(os.sep, "/")


def make_report(
    run_dirs,
    out,
    episodes: int = 100,
    transfer: bool = True,
    eval_seed: int = EVAL_SEED,
    markdown: Path | None = None,
    notes: list[str] = (),
) -> list[Path]:
    """Evaluate ``run_dirs`` and write the tables, curves and transfer table to ``out``.

    ``markdown`` puts ``results.md`` elsewhere (image links made relative to it); ``notes``
    (e.g. runs that failed) are listed at its top. Returns the paths written.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs = [load_run(d) for d in run_dirs]
    results = [evaluate_run(r, "mjx", episodes, eval_seed) for r in runs]
    rows = table_rows(results)
    md_path = Path(markdown) if markdown else out / "results.md"
    paths = [write_csv(out / "results.csv", rows, episodes), write_latex(out / "results.tex", rows)]
    curve_paths = write_curves(results, out)
    lines = [
        "# Results\n\n",
        f"Runs: {', '.join(r.name for r in runs)}. {episodes} deterministic episodes per seed "
        f"on MJX (eval seed {eval_seed}); cells are mean ± std over seeds; train s is each "
        f"seed's training wall time; RT is the reach step, averaged over successful "
        f"episodes; Return is the {STUDY_RETURN}.\n\n",
    ]
    lines += [f"*{n}*\n\n" for n in [*notes, *partial_notes(results)]]
    lines += ["## The study's tables\n\n", results_markdown(rows)]
    lines += ["## MJX evaluation time\n\n", timing_markdown(results), "\n"]
    if curve_paths:
        lines.append("## Learning curves\n\n")
        lines += [f"![{p.stem}]({_link(p, md_path)})\n\n" for p in curve_paths]
    if transfer:
        lines.append("## Transfer: MJX → PyBullet (same policies, same goals)\n\n")
        try:
            pairs = [
                (r, evaluate_run(r.run, "pybullet", episodes, eval_seed, random=False))
                for r in results
            ]
        except EvalError as exc:
            lines.append(f"*Transfer table skipped: {exc}*\n")
        else:
            t_rows = transfer_rows(pairs)
            paths.append(write_transfer_csv(out / "transfer.csv", t_rows))
            lines.append("Δ = PyBullet − MJX; final distance in m.\n\n")
            lines.append(transfer_markdown(t_rows))
    md_path.parent.mkdir(parents=True, exist_ok=True)
    md_path.write_text("".join(lines))
    return [md_path, *paths, *curve_paths]
