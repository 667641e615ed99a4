"""The study's report (``make benchmark-study``): both families' Tables 1/2 beside the study's rows.

``study_report`` reads each finished cell of ``bench/benchmark_study.py`` (``summary.json``,
``eval_mjx.json``, ``best.json``, ``tune/<cell>/tune.json``) and writes ``docs/results.md`` with
the raw ``results.csv`` / ``results.json``, the phase times and the learning curves beside it.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eval.report import (
    COLUMNS,
    CURVE_METRICS,
    ROLLING,
    _link,
    _slug,
    cell,
    curve_stats,
    env_label,
    markdown_table,
    read_curves,
    rolling_mean,
)
from eval.study import ENV_LABELS, STUDY, study_name
from hardware.metrics import over_seeds

STUDY_KEYS = ("50mm", "20mm", "10mm", "5mm")
"""The radii of the study's Tables 1/2."""
STUDY_TABLE = (
    [
        ("return", "Return"),
        ("train_wall_s", "Train s (batch)"),
        ("amortised_wall_s", "Train s / seed (amortised)"),
    ]
    + [(f"success_{k}", f"SR@{k}") for k in STUDY_KEYS]
    + [(f"reach_time_{k}", f"RT@{k}") for k in STUDY_KEYS]
)
FAMILY_TITLES = {
    "study": "Study settings (paper observation, −d², {steps:,} steps per seed, Optuna-tuned)",
    "mjx": "mjx-reach settings (goal-aware layouts, the project's rewards and hyperparameters)",
    "sb3": "SB3 reference rows (Stable-Baselines3 on the Gymnasium env, MuJoCo C; paper "
    "observation, −d², 200k steps, bundled SB3 hyperparameters, not tuned; one CPU process per "
    "seed, in parallel: Train s / seed is each seed's own wall time)",
}
PANELS = (
    ("on-policy", ("ppo", "a2c", "trpo", "acktr")),
    ("off-policy", ("ddpg", "td3", "sac")),
    ("HER", ("sac_her", "td3_her")),
)
"""Learning-curve panels: a −100-scale sparse return would flatten the others' in one axis."""


@dataclass
class StudyCell:
    """One finished cell of the study: its files, seed aggregates and best seed."""

    family: str
    name: str
    algo: str
    env: str
    obs: str
    summary: dict
    per_seed: dict[int, dict]
    random: dict[int, dict]
    best: dict
    tune: dict
    mean: dict
    std: dict
    curves: dict


def load_study_cell(run_dir: Path, family: str) -> StudyCell:
    """A cell from its ``summary.json``, ``eval_mjx.json``, ``best.json`` and ``tune.json``."""
    run_dir = Path(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    ev = json.loads((run_dir / "eval_mjx.json").read_text())
    per_seed = {int(s): m for s, m in ev["per_seed"].items()}
    best_path = run_dir / "best.json"
    tune_path = run_dir.parent / "tune" / run_dir.name / "tune.json"
    mean, std = over_seeds(per_seed)
    wall = float(summary["train_wall_s"])
    mean.update(train_wall_s=wall, amortised_wall_s=wall / len(per_seed))
    own = summary.get("train_wall_s_per_seed")  # SB3: one process per seed, side by side
    if own:
        mean["amortised_wall_s"] = float(np.mean(list(own.values())))
        std["amortised_wall_s"] = float(np.std(list(own.values())))
    return StudyCell(
        family,
        run_dir.name,
        summary["algo"],
        summary["env"],
        summary["obs"],
        summary,
        per_seed,
        {int(s): m for s, m in ev["random"].items()},
        json.loads(best_path.read_text()) if best_path.is_file() else {},
        json.loads(tune_path.read_text()) if tune_path.is_file() else {},
        mean,
        std,
        read_curves(run_dir),
    )


def _study_cells(c: StudyCell | None, paper: dict) -> list[str]:
    if c is None:
        return [cell_text(paper.get(k), k) for k, _ in STUDY_TABLE]
    return [cell(c.mean.get(k), c.std.get(k), k) for k, _ in STUDY_TABLE]


def cell_text(value, key: str) -> str:
    """A single value (the study's, or a derived one); ``–`` where the study gave none."""
    return cell(value, None, key) if value is not None else "–"


def study_tables(cells: list[StudyCell], family: str) -> str:
    """Table 1/2 of one family: ours (mean ± std over seeds) with the study's row under it."""
    parts = []
    for i, env in enumerate(ENV_LABELS, start=1):
        mine = [c for c in cells if c.family == family and c.env == env]
        if not mine:
            continue
        body = []
        for c in sorted(
            mine, key=lambda c: list(ALGO_ORDER).index(c.algo) if c.algo in ALGO_ORDER else 99
        ):
            name = study_name(c.algo)
            body.append([f"**{c.algo}** [{c.obs}]", str(len(c.per_seed))] + _study_cells(c, {}))
            paper = STUDY[env].get(name)
            if paper:
                body.append([f"study {name}", "10"] + _study_cells(None, _paper_row(paper)))
        rnd = over_seeds(mine[0].random)
        body.append(
            ["**random**", str(len(mine[0].random))]
            + [
                cell(rnd[0].get(k), rnd[1].get(k), k) if k in rnd[0] else "–"
                for k, _ in STUDY_TABLE
            ]
        )
        body.append(["study random", "–"] + _study_cells(None, _paper_row(STUDY[env]["random"])))
        parts.append(f"#### Table {i} — {env_label(env)}\n\n")
        parts.append(markdown_table(["Algorithm", "Seeds"] + [h for _, h in STUDY_TABLE], body))
        parts.append("\n")
    return "".join(parts)


ALGO_ORDER = ("a2c", "acktr", "ddpg", "ppo", "sac", "td3", "trpo", "sac_her", "td3_her")
"""The study's row order."""


def _paper_row(paper: dict) -> dict:
    """The study's numbers under our keys: its train time is per seed (one run per seed)."""
    return {**paper, "train_wall_s": None, "amortised_wall_s": paper.get("train_wall_s")}


def best_seed_table(cells: list[StudyCell]) -> str:
    """The robot's policy per cell (best seed by return) on MJX kinematic, MJX position mode and
    PyBullet: the transfer rows."""
    keys = ("return", "success_50mm", "success_20mm", "success_5mm")
    headers = ["Cell", "Env", "Best seed"] + [
        f"{dict(COLUMNS).get(k, k)}: kin / pos / PyBullet" for k in keys
    ]
    body = []
    for c in cells:
        if not c.best:
            continue
        kin, pos, pb = (
            c.best.get("kinematic", {}),
            c.best.get("position", {}),
            c.best.get("pybullet", {}),
        )
        body.append(
            [c.name, env_label(c.env).split(" (")[0], str(c.best["seed"])]
            + [" / ".join(cell_text(m.get(k), k) for m in (kin, pos, pb)) for k in keys]
        )
    return markdown_table(headers, body) if body else "*No best seed evaluated yet.*\n"


def tuning_table(cells: list[StudyCell]) -> str:
    headers = [
        "Cell",
        "Trials",
        "Complete",
        "Pruned",
        "Steps/trial",
        "Trials/program",
        "Best value (−d² return)",
        "Wall s",
        "Device",
        "Best parameters",
    ]
    body = []
    for c in cells:
        t = c.tune
        if not t:
            continue
        params = ", ".join(
            f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
            for k, v in t["best_params"].items()
        )
        body.append(
            [
                c.name,
                str(t["trials"]),
                str(t["complete"]),
                str(t["pruned"]),
                str(t["steps_per_trial"]),
                str(t["batch"]),
                f"{t['best_value']:.3f}",
                f"{t['wall_s']:.0f}",
                t["device"],
                params,
            ]
        )
    return markdown_table(headers, body) if body else "*No tuning recorded.*\n"


def study_curves(cells: list[StudyCell], family: str, out: Path) -> list[Path]:
    """Per env: return and SR@20 learning curves, one column per algorithm family."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for env in ENV_LABELS:
        mine = {
            c.algo.removeprefix("sb3_"): c
            for c in cells  # SB3 rows in the same panels
            if c.family == family and c.env == env and c.curves
        }
        if not mine:
            continue
        fig, axes = plt.subplots(len(CURVE_METRICS), len(PANELS), figsize=(14, 7), squeeze=False)
        for j, (panel, algos) in enumerate(PANELS):
            for i, (metric, label) in enumerate(CURVE_METRICS):
                ax = axes[i][j]
                for algo in algos:
                    stats = curve_stats(mine[algo].curves, metric) if algo in mine else None
                    if stats is None:
                        continue
                    steps, mean, std = stats
                    ax.plot(steps, mean, label=algo)
                    ax.fill_between(steps, mean - std, mean + std, alpha=0.25)
                ax.set_title(f"{panel}: {label}", fontsize=9)
                ax.set_xlabel("env steps per seed")
                ax.grid(alpha=0.3)
                if ax.lines:
                    ax.legend(fontsize=8)
        fig.suptitle(
            f"{env_label(env)}, {family} settings: training curves "
            f"(mean ± std over seeds, rolling {ROLLING})"
        )
        fig.tight_layout()
        path = out / f"curves_{family}_{_slug(env_label(env).split(' (')[0])}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths


def steps_to(curves: dict, metric: str, level: float) -> float:
    """Env steps per seed at which the seed-mean rolling training ``metric`` first reaches
    ``level`` (NaN if never): the sample-efficiency measure of the findings."""
    stats = curve_stats(curves, metric)
    if stats is None:
        return float("nan")
    steps, mean, _ = stats
    hit = np.flatnonzero(np.nan_to_num(mean, nan=-np.inf) >= level)
    return float(steps[hit[0]]) if hit.size else float("nan")


def drawdown(curves: dict) -> float:
    """Mean over seeds of the largest fall of the rolling training return below its running
    best: how much training loses of what it had learnt (the instability measure)."""
    falls = []
    for c in curves.values():
        r = rolling_mean(c["return"])
        r = r[np.isfinite(r)]
        if r.size:
            falls.append(float(np.max(np.maximum.accumulate(r) - r)))
    return float(np.mean(falls)) if falls else float("nan")


def _within(cells: dict, best: str, claimed: tuple[str, ...], key: str) -> str:
    """Whether each claimed algorithm lies within one seed std of the best: ties explained."""
    parts = []
    for a in claimed:
        if a not in cells or a == best:
            continue
        gap = cells[best].mean[key] - cells[a].mean[key]
        spread = max(cells[best].std.get(key, 0.0), cells[a].std.get(key, 0.0))
        parts.append(
            f"{a} trails {best} by {gap:.3g} "
            + (
                "(within one seed std: a tie at this seed count)"
                if gap <= spread
                else f"(beyond one seed std, {spread:.2g})"
            )
        )
    return ("; ".join(parts) + ".") if parts else ""


def findings(cells: list[StudyCell]) -> str:
    """The study's findings, one by one, checked against the study-settings numbers."""
    env1, env2 = list(ENV_LABELS)
    e1 = {c.algo: c for c in cells if c.family == "study" and c.env == env1}
    e2 = {c.algo: c for c in cells if c.family == "study" and c.env == env2}
    lines = []

    def verdict(ok: bool | None) -> str:
        return "**holds**" if ok else "**does not hold**" if ok is not None else "**open**"

    def rank(cells_, key):
        return sorted(cells_, key=lambda a: -np.nan_to_num(cells_[a].mean.get(key), nan=-1e9))

    if e1:
        order = rank(e1, "return")
        top = order[:2]
        ok = {"td3", "trpo"} <= set(e1) and set(top) == {"td3", "trpo"}
        ok = ok if {"td3", "trpo"} <= set(e1) else None
        lines.append(
            f"1. *TD3 and TRPO give the best Env1 return* — {verdict(ok)}: our order "
            + ", ".join(f"{a} {e1[a].mean['return']:.3f}" for a in order)
            + f". {_within(e1, order[0], ('td3', 'trpo'), 'return')}"
        )
        prec = rank(e1, "success_5mm")
        top = e1[prec[0]].mean["success_5mm"]
        ok = (e1["td3"].mean["success_5mm"] >= top) if "td3" in e1 and top > 0 else None
        lines.append(
            f"2. *TD3 is the most precise (SR@5 mm, Env1)* — {verdict(ok)}: "
            + ", ".join(f"{a} {e1[a].mean['success_5mm']:.2f}" for a in prec)
            + (
                ". No agent ends within 5 mm at this budget."
                if top == 0
                else f". {_within(e1, prec[0], ('td3',), 'success_5mm')}"
            )
        )
        eff = {a: steps_to(c.curves, "success_50mm", 0.9) for a, c in e1.items()}
        order = sorted(eff, key=lambda a: np.nan_to_num(eff[a], nan=np.inf))
        claim = {"ddpg", "trpo", "sac"}
        ok = set(order[:3]) == claim if claim <= set(e1) else None
        lines.append(
            f"3. *DDPG, TRPO and SAC are the most sample-efficient* — {verdict(ok)}: env "
            "steps per seed until the seed-mean rolling training SR@50 mm reaches 0.9 "
            "on Env1: "
            + ", ".join(
                f"{a} {eff[a]:,.0f}" if math.isfinite(eff[a]) else f"{a} never" for a in order
            )
            + "."
        )
    if e2:
        rnd_mean, rnd_std = over_seeds(next(iter(e2.values())).random)
        bar = rnd_mean["return"] + 2 * rnd_std["return"]
        beat = [a for a, c in e2.items() if c.mean["return"] > bar]
        her = {a for a in e2 if a.endswith("_her")}
        ok = (set(beat) == her) if her else None
        lines.append(
            f"4. *Only the HER agents beat the random policy on Env2* — {verdict(ok)}: "
            f"random {rnd_mean['return']:.3f} (beating it: return above random + 2 std "
            f"= {bar:.3f}); above it: {', '.join(beat) or 'none'}. The paper "
            "observation holds no goal: a non-HER agent can at best aim at the goal "
            "region's centre, which can lift it a little above random."
        )
    pairs = [(b, f"{b}_her") for b in ("sac", "td3")]
    rows = [
        (b, h, env) for env, d in ((env1, e1), (env2, e2)) for b, h in pairs if b in d and h in d
    ]
    if rows:
        parts, ok = [], True
        for b, h, env in rows:
            d = e1 if env == env1 else e2
            db, dh = drawdown(d[b].curves), drawdown(d[h].curves)
            ok &= dh > db
            parts.append(f"{env_label(env).split(' (')[0]}: {h} {dh:.3f} vs {b} {db:.3f}")
        lines.append(
            f"5. *HER destabilises training* — {verdict(ok)}: largest fall of the "
            "rolling training return below its running best, mean over seeds (−d² "
            "scale): " + "; ".join(parts) + "."
        )
    return "\n".join(lines) + "\n" if lines else "*No study-settings cell finished yet.*\n"


def phase_table(rows: list[dict]) -> str:
    """Seconds per phase and cell (the last record of each), with each phase's total."""
    per: dict[str, dict[str, float]] = {}
    device = {}
    for r in rows:
        per.setdefault(r["cell"], {})[r["phase"]] = float(r["seconds"])
        device[r["cell"]] = r.get("device", "")
    phases = ("tune", "train", "eval", "best")
    body = [
        [cell_name, device[cell_name]] + [f"{t[p]:.0f}" if p in t else "–" for p in phases]
        for cell_name, t in per.items()
    ]
    totals = [sum(t.get(p, 0.0) for t in per.values()) for p in phases]
    body.append(["**total**", ""] + [f"**{x:.0f}**" for x in totals])
    table = markdown_table(["Cell", "Device", "Tune s", "Train s", "Eval s", "Best seed s"], body)
    return table + f"\nAll phases: {sum(totals) / 60:.1f} min.\n"


def targets(cells: list[StudyCell]) -> str:
    """Issue 16's targets: the 18 study cells at 10 seeds; Env2 SR@5 mm ≥ 0.9 in the mjx family
    for the HER agents and the goal-aware on-policy ones."""
    study = [c for c in cells if c.family == "study"]
    full = [c for c in study if len(c.per_seed) >= 10]
    lines = [
        f"- Study-settings cells filled: {len(study)} of {2 * len(ALGO_ORDER)}, "
        f"{len(full)} of them with 10 seeds."
    ]
    on_policy = dict(PANELS)["on-policy"]
    goal = [
        c
        for c in cells
        if c.family == "mjx"
        and c.env == list(ENV_LABELS)[1]
        and (c.algo.endswith("_her") or c.algo in on_policy)
    ]
    for c in goal:
        sr = c.mean["success_5mm"]
        lines.append(
            f"- mjx-reach Env2 {c.name}: SR@5 mm {sr:.2f} "
            + ("(target ≥ 0.9 met)" if sr >= 0.9 else "(target ≥ 0.9 not met)")
        )
    return "\n".join(lines) + "\n"


def write_study_csv(path: Path, cells: list[StudyCell]) -> Path:
    keys = [k for k, _ in STUDY_TABLE] + ["final_distance"]
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            ["family", "cell", "algorithm", "env", "obs", "seeds", "best_seed"]
            + [f"{k}_{s}" for k in keys for s in ("mean", "std")]
        )
        for c in cells:
            writer.writerow(
                [c.family, c.name, c.algo, c.env, c.obs, len(c.per_seed), c.best.get("seed", "")]
                + [x for k in keys for x in (c.mean.get(k), c.std.get(k))]
            )
    return path


def study_report(
    runs_dir,
    names: list[tuple[str, str]],
    out_md,
    scale: dict,
    notes: list[str] = (),
    device: str | None = None,
    partial: bool = False,
) -> list[Path]:
    """``docs/results.md`` for the study: both families' Tables 1/2 beside the study's rows,
    tuning provenance, best seeds and transfer rows, learning curves and the findings; raw
    ``results.csv`` / ``results.json`` and per-cell phase times in ``<out_md stem>/``."""
    runs_dir, out_md = Path(runs_dir), Path(out_md)
    out = out_md.with_suffix("")
    out.mkdir(parents=True, exist_ok=True)
    cells = [load_study_cell(runs_dir / name, family) for family, name in names]
    logs = [d / name / "phases.jsonl" for _, name in names for d in (runs_dir / "tune", runs_dir)]
    phase_rows = [line for log in logs if log.is_file() for line in log.read_text().splitlines()]
    paths = [write_study_csv(out / "results.csv", cells)]
    raw = [
        {
            "family": c.family,
            "cell": c.name,
            "algo": c.algo,
            "env": c.env,
            "obs": c.obs,
            "seeds": sorted(c.per_seed),
            "per_seed": c.per_seed,
            "mean": c.mean,
            "std": c.std,
            "random": c.random,
            "best": c.best,
            "tune": c.tune,
            "train_wall_s": c.summary["train_wall_s"],
            "compile_s": c.summary.get("compile_s"),
            "steps_per_seed": c.summary["total_steps_per_seed"],
            "algo_config": c.summary.get("algo_config"),
            "env_options": c.summary.get("env_options"),
        }
        for c in cells
    ]
    (out / "results.json").write_text(
        json.dumps({"scale": scale, "device": device, "cells": raw}, indent=2, default=float)
    )
    paths.append(out / "results.json")
    if phase_rows:
        (out / "phases.jsonl").write_text("\n".join(phase_rows) + "\n")
        paths.append(out / "phases.jsonl")
    families = [f for f in FAMILY_TITLES if any(c.family == f for c in cells)]
    curve_paths = [p for f in families for p in study_curves(cells, f, out)]
    devices = sorted({str(d) for c in cells for d in [c.tune.get("device")] if d})
    where = device or ", ".join(devices) or "see phases"
    lines = [
        "<!-- Written by `make benchmark-study` (bench/benchmark_study.py). -->\n",
        "# Results: the study's Tables 1–2, reproduced and surpassed\n\n",
        f"> **Scale of this page.** {scale['seeds']} seeds per cell trained in one program; "
        f"study settings: {scale['steps']:,} env steps per seed, Optuna "
        f"{scale['tune_trials']} trials × {scale['tune_steps']:,} steps "
        f"({scale['tune_batch']} trials per compiled program); mjx-reach settings: "
        f"{f'{m:,} env steps per seed' if (m := scale.get('mjx_steps')) else 'bundled'}"
        f"; SB3 rows: the study settings' steps; {scale['episodes']} "
        f"deterministic evaluation episodes per seed on MJX (the fixed evaluation goals, "
        f"scored with the study's −d²). Device: {where}."
        + (
            " **Partial**: the run stopped at its time limit; rerun the command to resume."
            if partial
            else ""
        )
        + "\n\n",
    ]
    lines += [f"*{n}*\n\n" for n in notes]
    lines.append(
        "Every cell: mean ± std over seeds. *Train s (batch)* is the wall time of the "
        "whole batched run (compile included), which every seed of the cell shared; "
        "*Train s / seed (amortised)* is that over the number of seeds. The study's "
        "train time (one run per seed, two V100s per node) is in the amortised column "
        "of its rows. RT is the 1-based step of first reach, averaged over the "
        "successful episodes; the study's RT values are not in our record (–).\n\n"
    )
    for family in families:
        title = FAMILY_TITLES[family].format(steps=scale["steps"])
        lines += [f"## {title}\n\n", study_tables(cells, family), "\n"]
    lines += ["## The study's findings, checked (study settings)\n\n", findings(cells), "\n"]
    lines += ["## Targets (issue 16)\n\n", targets(cells), "\n"]
    lines += ["## Tuning (Optuna TPE + median pruner)\n\n", tuning_table(cells), "\n"]
    lines += [
        "## The robot's policy: best seed by return, and its transfer rows\n\n",
        "MJX kinematic (the study's teleporting arm), MJX position mode (servo-like "
        "actuators) and PyBullet, on the same evaluation goals.\n\n",
        best_seed_table(cells),
        "\n",
    ]
    if phase_rows:
        lines += ["## Phase times\n\n", phase_table([json.loads(r) for r in phase_rows]), "\n"]
    if curve_paths:
        lines.append("## Learning curves\n\n")
        lines += [f"![{p.stem}]({_link(p, out_md)})\n\n" for p in curve_paths]
    lines.append(
        f"Raw numbers: [{_link(out / 'results.csv', out_md)}]"
        f"({_link(out / 'results.csv', out_md)}), "
        f"[{_link(out / 'results.json', out_md)}]({_link(out / 'results.json', out_md)})"
        + (
            f", phase times [{_link(out / 'phases.jsonl', out_md)}]"
            f"({_link(out / 'phases.jsonl', out_md)})"
            if phase_rows
            else ""
        )
        + ".\n"
    )
    out_md.write_text("".join(lines))
    return [out_md, *paths, *curve_paths]
