"""The study's page (``mjx-reach study``): Tables 1–2 of the study's protocol beside the paper's.

``study_report(results_dir, out_md)`` reads only the raw files ``mjx-reach study`` leaves per
cell in ``results_dir/<cell>/`` (``eval.json``, ``config.json``, ``tune.json``,
``phases.jsonl``, ``curves.csv``), those of the ``mjx`` family's cells in
``results_dir/mjx/<cell>/`` (the bundled settings, untuned), those of the ``sb3`` family's rows
in ``results_dir/sb3/<row>/`` (Stable-Baselines3 on the study cells) and the study's printed tables
(``eval.study``), so the page is rebuilt byte for byte from committed files (``mjx-reach study
--report-only``). Every number over seeds is the mean, the sample std (ddof = 1) and a seeded
95 % bootstrap CI.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from eval.report import markdown_table
from eval.study import (
    ALGORITHM_NAMES,
    ENV1,
    ENV2,
    ENV_LABELS,
    RADII,
    covered_s,
    paper_row,
    seed_stats,
    seeds_label,
)

ALGO_ORDER = ("a2c", "acktr", "ddpg", "ppo", "sac", "td3", "trpo", "sac_her", "td3_her")
"""The study's row order."""
CELLS = 2 * len(ALGO_ORDER)
OURS = "mjx-reach, study protocol"
PAPER = "study (paper)"
MJX = "mjx-reach, our settings"
"""The rows of the ``mjx`` family: our bundled settings, not the study's protocol."""
MJX_DIR = "mjx"
"""Where the ``mjx`` family's cells are, under the results directory."""
SB3 = "SB3 reference (ours)"
"""The rows of the ``sb3`` family: Stable-Baselines3 run by us, not the paper's SB2 numbers."""
SB3_DIR = "sb3"
SB3_ROWS = {ENV1: ("a2c", "ppo", "trpo"), ENV2: ("a2c", "ppo", "trpo", "sac_her")}
"""Per env, the study algorithms with an SB3 row (``train.study_sb3.CELLS``)."""
METRICS = ["return"] + [f"success_{r}" for r in RADII]
VERDICTS = ("holds", "contradicted", "explained", "not yet measurable")
ABLATION_DIR = "ablation"
"""Where the ablation files are, under the results directory (``bench/study_ablation.py``)."""

DEVIATIONS = (
    "Simulator: MJX (MuJoCo XLA) with the arm's kinematic mode (joint targets reached within "
    "the step, as PyBullet's reset-joint teleport in the study), geometry from primitives sized "
    "from the links, not the study's STL meshes.",
    "Framework: JAX trainers of this project, not Stable-Baselines 2; seeds of a cell train "
    "side by side in one compiled program (the study ran one process per seed), and trials of a "
    "tuning round likewise (at most 10 per round, TPE with constant_liar).",
    "A seed whose training chunk ends in NaN/inf is frozen at its state before that chunk, its "
    "last finite one, while the others train on, and is evaluated there (as a separate process "
    "per seed would have kept its last checkpoint); the Seeds column counts such seeds and the "
    "per-seed table names the quantity and env step.",
    "Actions are normalised to [-1, 1] and scaled to joint increments by the env; the "
    "observation is the study's (end effector, joints, goal-free for the non-HER agents; HER: "
    "a goal dict), with the gripper joint included as in the study's layout of this project.",
    "Tuned fields: the dynamic (batchable) fields of each algorithm with RL-Zoo's ranges "
    "(train/search/<algo>.yaml); the structural ones RL-Zoo also sampled (n_steps, batch size, "
    "epochs, buffer size, train frequency, network) stay as pinned in "
    "train/study_cells/<cell>.yaml: SB2's defaults except where the table below lists them. "
    "SB2's single learning rate is one sampled value for actor and critic (and SAC's "
    "temperature).",
    "Pruning: the median pruner sees the return of a short evaluation (see Tuning) reported "
    "during each trial; the objective is the mean -d² return of the full evaluation at the "
    "trial's end.",
    "Observation normalisation (running mean/std) is on for every agent (SB2 and RL-Zoo's "
    "default is off; the table below lists it per cell).",
    "Reach time: ours is 1-based and averages every successful episode (an episode within X "
    "after its first step counts 1); the study's column (RT study def.) is the 0-based first "
    "index of the last successful episode only, as its script kept one value.",
    "Steps per seed are whole training chunks: each cell's count is in the per-cell table "
    "(within 1 % of 200,000 where it is not exact).",
)


_ZOO_NORMALIZE = {"normalize_obs": ("RL-Zoo normalize", False)}
_MLP = {"hidden": ("policy layers", [64, 64])}
_SB2_TD3 = {
    "buffer_size": ("buffer_size", 50_000),
    "batch_size": ("batch_size", 128),
    "collect_steps": ("train_freq", 100),
    "grad_steps": ("gradient_steps", 100),
    "learning_starts": ("learning_starts", 100),
    "tau": ("tau", 0.005),
    "policy_delay": ("policy_delay", 2),
    "target_noise": ("target_policy_noise", 0.2),
    "noise_clip": ("target_noise_clip", 0.5),
}
_SB2_SAC = {
    "buffer_size": ("buffer_size", 50_000),
    "batch_size": ("batch_size", 64),
    "collect_steps": ("train_freq", 1),
    "grad_steps": ("gradient_steps", 1),
    "learning_starts": ("learning_starts", 100),
    "tau": ("tau", 0.005),
    "init_alpha": ("ent_coef 'auto' initial value", 1.0),
}
_HER = {"her_k": ("n_sampled_goal", 4), "her_strategy": ("goal_selection_strategy", "future")}
SB2_DEFAULTS = {
    "a2c": {"rollout_len": ("n_steps", 5), "vf_coef": ("vf_coef", 0.25)}
    | {"ent_coef": ("ent_coef", 0.01), "max_grad_norm": ("max_grad_norm", 0.5)}
    | {"learning_rate": ("learning_rate", 7e-4), "optimizer": ("RMSprop", "rmsprop")},
    "acktr": {"rollout_len": ("n_steps", 20), "learning_rate": ("learning_rate", 0.25)}
    | {"lr_schedule": ("lr_schedule", "linear"), "max_kl": ("kfac_clip", 0.001)}
    | {"vf_coef": ("vf_coef", 0.25), "ent_coef": ("ent_coef", 0.01)},
    "ppo": {"rollout_len": ("n_steps", 128), "minibatches": ("nminibatches", 4)}
    | {"epochs": ("noptepochs", 4), "learning_rate": ("learning_rate", 2.5e-4)}
    | {"clip_eps": ("cliprange", 0.2), "ent_coef": ("ent_coef", 0.01)}
    | {"vf_coef": ("vf_coef", 0.5), "gae_lambda": ("lam", 0.95)},
    "trpo": {"rollout_len": ("timesteps_per_batch", 1024), "max_kl": ("max_kl", 0.01)}
    | {"cg_iters": ("cg_iters", 10), "cg_damping": ("cg_damping", 0.01)}
    | {"gae_lambda": ("lam", 0.98), "vf_epochs": ("vf_iters", 3)},
    "td3": _SB2_TD3,
    "td3_her": _SB2_TD3 | _HER,
    "sac": _SB2_SAC,
    "sac_her": _SB2_SAC | _HER,
    "ddpg": {
        "buffer_size": ("buffer_size", 50_000),
        "batch_size": ("batch_size", 128),
        "collect_steps": ("nb_rollout_steps", 100),
        "grad_steps": ("nb_train_steps", 50),
        "tau": ("tau", 0.001),
        "actor_lr": ("actor_lr", 1e-4),
        "critic_lr": ("critic_lr", 1e-3),
    },
}
"""Per algorithm, the constructor defaults of Stable-Baselines 2.10 that the study ran wherever
its tuning did not set them, by our field: (SB2's keyword, its value); every one also has SB2's
[64, 64] policy layers and RL-Zoo's ``normalize: false``. The page lists each pinned, untuned
field of a cell that differs from them."""


def sb2_differences(cells: list[Cell]) -> list[list[str]]:
    """``[field, ours, SB2 keyword = value, cells]`` for every untuned pinned field whose value
    is not SB2's default (``SB2_DEFAULTS``), the cells that share it on one row."""
    rows: dict[tuple, list[str]] = {}
    for c in cells:
        pinned, tuned = c.config["settings"]["algo_config"], c.config["tuned"]
        for field, (keyword, value) in (SB2_DEFAULTS[c.algo] | _MLP | _ZOO_NORMALIZE).items():
            ours = pinned.get(field)
            if field in tuned or ours is None or ours == value:
                continue
            rows.setdefault((field, str(ours), f"{keyword} = {value}"), []).append(c.name)
    return [[*key, ", ".join(names)] for key, names in rows.items()]


@dataclass
class Cell:
    """One finished cell's raw files."""

    name: str
    algo: str
    env: str
    eval: dict
    config: dict
    tune: dict
    phases: list[dict]
    curves: dict

    @property
    def primary(self) -> str:
        return self.eval["primary_mode"]

    @property
    def other(self) -> str | None:
        """The other evaluation mode, None where the cell was evaluated in one mode only."""
        mode = "deterministic" if self.primary == "stochastic" else "stochastic"
        return mode if mode in self.eval else None

    def stats(self, mode: str, key: str) -> dict:
        return seed_stats([m.get(key) for m in self.eval[mode].values()])


def _read_curves(path: Path) -> dict[int, dict[str, np.ndarray]]:
    if not path.is_file():
        return {}
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out: dict[int, dict[str, list]] = {}
    for r in rows:
        seed = int(r.pop("seed"))
        for k, v in r.items():
            out.setdefault(seed, {}).setdefault(k, []).append(float(v or "nan"))
    return {s: {k: np.array(v) for k, v in cols.items()} for s, cols in out.items()}


def load_cells(results: Path) -> list[Cell]:
    """Every cell of ``results`` with an ``eval.json``, in the study's order."""
    cells = []
    for path in sorted(Path(results).glob("*/eval.json")):
        d = path.parent
        ev = json.loads(path.read_text())
        phases = d / "phases.jsonl"
        tune = d / "tune.json"
        cells.append(
            Cell(
                d.name,
                ev["algo"],
                ev["env"],
                ev,
                json.loads((d / "config.json").read_text()),
                json.loads(tune.read_text()) if tune.is_file() else {},
                [json.loads(x) for x in phases.read_text().splitlines()]
                if phases.is_file()
                else [],
                _read_curves(d / "curves.csv"),
            )
        )
    order = {a: i for i, a in enumerate(ALGO_ORDER)}
    return sorted(cells, key=lambda c: (list(ENV_LABELS).index(c.env), order.get(c.algo, 99)))


def _digits(key: str) -> int:
    return 3 if key == "return" else 1 if key.startswith(("reach", "train")) else 2


def fmt(value, key: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "–"
    return f"{value:.{_digits(key)}f}"


def fmt_stats(s: dict, key: str, ci: bool = False) -> str:
    if not math.isfinite(s["mean"]):
        return "–"
    text = fmt(s["mean"], key)
    if math.isfinite(s["std"]):
        text += f" ± {fmt(s['std'], key)}"
    if ci and math.isfinite(s["ci_low"]):
        text += f" [{fmt(s['ci_low'], key)}, {fmt(s['ci_high'], key)}]"
    return text


def name_of(algo: str) -> str:
    return ALGORITHM_NAMES.get(algo, algo)


def _reach_times(c: Cell, mode: str) -> list[str]:
    return [
        f"{fmt(c.stats(mode, f'reach_time_{r}')['mean'], 'reach')} / "
        f"{fmt(c.stats(mode, f'reach_time_study_{r}')['mean'], 'reach')}"
        for r in RADII
    ]


def _row(label: str, algo: str, c: Cell | None) -> list[str]:
    """A row of ours (``label``: which family) in the cell's primary mode, or *not run yet*."""
    if c is None:
        return [f"{label} {name_of(algo)}", "–", "0", "*not run yet*"] + ["–"] * 9
    mode = c.primary
    wall = c.eval["train_wall_s"] / len(c.eval["seeds"])
    # the SB3 rows' seeds train one process each: their train_wall_s is the sum over seeds
    whole = "CPU, seeds' sum" if "train_wall_s_per_seed" in c.eval else "batch"
    return (
        [f"**{label} {name_of(algo)}**", mode[:5] + ".", seeds_label(c.eval)]
        + [fmt_stats(c.stats(mode, "return"), "return", ci=True)]
        + [fmt_stats(c.stats(mode, f"success_{r}"), "success") for r in RADII]
        + _reach_times(c, mode)
        + [f"{fmt(wall, 'train')} ({whole} {fmt(c.eval['train_wall_s'], 'train')})"]
    )


def _random_row(label: str, c: Cell, what: str = "uniform") -> list[str]:
    """The random policy on the goals of ``c``'s evaluation."""
    return (
        [f"**{label} random**", what, str(len(c.eval["random"]))]
        + [fmt_stats(c.stats("random", "return"), "return", ci=True)]
        + [fmt_stats(c.stats("random", f"success_{r}"), "success") for r in RADII]
        + _reach_times(c, "random")
        + ["–"]
    )


def main_table(cells: list[Cell], env: str, mjx: list[Cell] = (), sb3: list[Cell] = ()) -> str:
    """Table 1/2: per algorithm the paper's row, then ours in the study's evaluation mode,
    then the ``mjx`` family's (the bundled settings) deterministic one, then the ``sb3``
    family's (``SB3_ROWS``) in the study's mode."""
    headers = ["Row", "Eval", "Seeds", "Return [95 % CI]"]
    headers += [f"SR@{r}" for r in RADII] + [f"RT@{r} ours / study def." for r in RADII]
    headers += ["Train s / seed"]
    body = []
    mine = {c.algo: c for c in cells if c.env == env}
    bundled = {c.algo: c for c in mjx if c.env == env}
    reference = {c.algo.removeprefix("sb3_"): c for c in sb3 if c.env == env}
    for algo in ALGO_ORDER:
        paper = paper_row(env, algo)
        body.append(
            [f"{PAPER} {name_of(algo)}", "study's", "10", fmt(paper["return"], "return")]
            + [fmt(paper[f"success_{r}"], "success") for r in RADII]
            + [f"– / {fmt(paper[f'reach_time_{r}'], 'reach')}" for r in RADII]
            + [fmt(paper["train_wall_s"], "train")]
        )
        body.append(_row(OURS, algo, mine.get(algo)))
        body.append(_row(MJX, algo, bundled.get(algo)))
        if algo in SB3_ROWS[env]:
            body.append(_row(SB3, algo, reference.get(algo)))
    paper = paper_row(env, "random")
    body.append(
        [f"{PAPER} random", "–", "10", fmt(paper["return"], "return")]
        + [fmt(paper[f"success_{r}"], "success") for r in RADII]
        + [f"– / {fmt(paper[f'reach_time_{r}'], 'reach')}" for r in RADII]
        + [fmt(paper["train_wall_s"], "train")]
    )
    if mine:
        body.append(_random_row(OURS, next(iter(mine.values()))))
    if bundled:
        c = next(iter(bundled.values()))
        body.append(_random_row(MJX, c, f"uniform, {c.eval['episodes']:,} ep."))
    return markdown_table(headers, body)


def other_mode_table(cells: list[Cell]) -> str:
    headers = ["Cell", "Eval", "Return [95 % CI]"] + [f"SR@{r}" for r in RADII]
    body = [
        [c.name, c.other, fmt_stats(c.stats(c.other, "return"), "return", ci=True)]
        + [fmt_stats(c.stats(c.other, f"success_{r}"), "success") for r in RADII]
        for c in cells
        if c.other
    ]
    return markdown_table(headers, body) if body else "*No cell finished yet.*\n"


def per_seed_table(cells: list[Cell]) -> str:
    headers = ["Cell", "Seed", "Eval", "Return"] + [f"SR@{r}" for r in RADII]
    headers += ["Final distance (m)", "Other mode return"]
    body = []
    for c in cells:
        for seed in c.eval["seeds"]:
            m = c.eval[c.primary][str(seed)]
            o = c.eval[c.other][str(seed)]["return"] if c.other else None
            why = c.eval.get("diverged", {}).get(str(seed))
            label = f"{seed} (diverged: {why}; frozen there)" if why else str(seed)
            body.append(
                [c.name, label, c.primary[:5] + ".", fmt(m["return"], "return")]
                + [fmt(m[f"success_{r}"], "success") for r in RADII]
                + [f"{m['final_distance']:.4f}", fmt(o, "return")]
            )
    return markdown_table(headers, body) if body else "*No cell finished yet.*\n"


def config_table(cells: list[Cell], rel: str) -> str:
    headers = ["Cell", "Steps / seed", "Settings", "Tuned values", "Resolved config"]
    body = []
    for c in cells:
        steps = c.eval["steps_per_seed"]
        off = 100.0 * (steps - c.eval["steps_asked"]) / c.eval["steps_asked"]
        tuned = ", ".join(f"{k}={_short(v)}" for k, v in sorted(c.config["tuned"].items()))
        body.append(
            [
                c.name,
                f"{steps:,} ({off:+.2f} %)",
                f"`{c.config['settings_file']}`",
                tuned or "–",
                f"[config.json]({rel}/{c.name}/config.json)",
            ]
        )
    return markdown_table(headers, body) if body else "*No cell finished yet.*\n"


def _short(v) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def tuning_table(cells: list[Cell]) -> str:
    headers = ["Cell", "Trials", "Complete", "Pruned", "Steps / trial", "Per round"]
    headers += ["Best value (−d² return)", "Wall s", "Device"]
    body = [
        [
            c.name,
            str(t["trials"]),
            str(t["complete"]),
            str(t["pruned"]),
            f"{t['steps_per_trial']:,}",
            str(t["round"]),
            fmt(t["best_value"], "return"),
            f"{t['wall_s']:.0f}",
            t["device"],
        ]
        for c in cells
        if (t := c.tune)
    ]
    return markdown_table(headers, body) if body else "*No tuning recorded.*\n"


def phase_table(cells: list[Cell]) -> tuple[str, float]:
    """Seconds per phase and cell (the last record of each phase) with the device it ran on."""
    body, total = [], 0.0
    for c in cells:
        last = {r["phase"]: r for r in c.phases}
        for phase in ("tune", "train", "eval"):
            if phase in last:
                r = last[phase]
                total += float(r["seconds"])
                body.append([c.name, phase, f"{r['seconds']:.0f}", r["device"], r["time"]])
    table = markdown_table(["Cell", "Phase", "Seconds", "Device", "Finished (UTC)"], body)
    return (table if body else "*No phase recorded.*\n"), total


def command_of(cell: Cell) -> str:
    """The command the user ran for ``cell``: ``--jobs``'s own (``launched_by``) for a cell run
    in one of its processes, else the cell's."""
    return cell.config.get("launched_by", cell.config["command"])


def elapsed_s(cells: list[Cell]) -> float:
    """Seconds during which at least one phase of ``cells`` ran: the union of every phase
    record's interval (a phase run again after an interruption counts both times), so cells
    run side by side (``--jobs``) count once and the pauses between sessions not at all."""
    spans = []
    for c in cells:
        for r in c.phases:
            end = datetime.strptime(r["time"], "%Y-%m-%dT%H:%M:%SZ")
            end = end.replace(tzinfo=UTC).timestamp()
            spans.append((end - float(r["seconds"]), end))
    return covered_s(spans)


def steps_to(curves: dict, metric: str, level: float) -> float:
    """Env steps per seed at which the seed-mean training ``metric`` (per logged chunk) first
    reaches ``level``; NaN if never."""
    usable = [c for c in curves.values() if metric in c]
    if not usable:
        return float("nan")
    n = min(len(c[metric]) for c in usable)
    mean = np.nanmean(np.stack([c[metric][:n] for c in usable]), axis=0)
    hit = np.flatnonzero(np.nan_to_num(mean, nan=-np.inf) >= level)
    return float(usable[0]["env_steps"][hit[0]]) if hit.size else float("nan")


def drawdown(curves: dict) -> float:
    """Mean over seeds of the largest fall of the training return below its running best."""
    falls = []
    for c in curves.values():
        r = c.get("return", np.array([]))
        r = r[np.isfinite(r)]
        if r.size:
            falls.append(float(np.max(np.maximum.accumulate(r) - r)))
    return float(np.mean(falls)) if falls else float("nan")


def _overlap(a: dict, b: dict) -> bool:
    return a["ci_low"] <= b["ci_high"] and b["ci_low"] <= a["ci_high"]


def _ret(c: Cell) -> dict:
    return c.stats(c.primary, "return")


def _best_env1_return(e1: dict, e2: dict) -> tuple[str, str, str]:
    claim = "TD3 and TRPO give the best Env1 return"
    if len(e1) < len(ALGO_ORDER):
        return claim, VERDICTS[3], f"{len(e1)} of 9 Env1 cells finished"
    order = sorted(e1, key=lambda a: -_ret(e1[a])["mean"])
    best = _ret(e1[order[0]])
    if set(order[:2]) == {"td3", "trpo"}:
        verdict = VERDICTS[0]
    elif all(_overlap(_ret(e1[a]), best) for a in ("td3", "trpo")):
        verdict = VERDICTS[2] + " (their CIs overlap the best's: a tie at 10 seeds)"
    else:
        verdict = VERDICTS[1]
    return claim, verdict, ", ".join(f"{a} {_ret(e1[a])['mean']:.3f}" for a in order)


def _td3_most_precise(e1: dict, e2: dict) -> tuple[str, str, str]:
    claim = "TD3 is the most precise agent on Env1 (SR@5 mm)"
    if len(e1) < len(ALGO_ORDER):
        return claim, VERDICTS[3], f"{len(e1)} of 9 Env1 cells finished"
    sr = {a: e1[a].stats(e1[a].primary, "success_5mm") for a in e1}
    order = sorted(sr, key=lambda a: -sr[a]["mean"])
    if order[0] == "td3":
        verdict = VERDICTS[0]
    elif _overlap(sr["td3"], sr[order[0]]):
        verdict = VERDICTS[2] + " (TD3's CI overlaps the best's)"
    else:
        verdict = VERDICTS[1]
    return claim, verdict, ", ".join(f"{a} {sr[a]['mean']:.2f}" for a in order)


def _most_sample_efficient(e1: dict, e2: dict) -> tuple[str, str, str]:
    claim = "DDPG, TRPO and SAC are the most sample-efficient (Env1)"
    if len(e1) < len(ALGO_ORDER):
        return claim, VERDICTS[3], f"{len(e1)} of 9 Env1 cells finished"
    eff = {a: steps_to(c.curves, "success_50mm", 0.9) for a, c in e1.items()}
    order = sorted(eff, key=lambda a: np.nan_to_num(eff[a], nan=np.inf))
    verdict = VERDICTS[0] if set(order[:3]) == {"ddpg", "trpo", "sac"} else VERDICTS[1]
    text = ", ".join(f"{a} {eff[a]:,.0f}" if math.isfinite(eff[a]) else f"{a} never" for a in order)
    return claim, verdict, "env steps until the seed-mean training SR@50 reaches 0.9: " + text


def _only_her_beats_random(e1: dict, e2: dict) -> tuple[str, str, str]:
    claim = "Only the HER agents beat the random policy on Env2"
    if not e2:
        return claim, VERDICTS[3], "no Env2 cell finished"
    rnd = next(iter(e2.values())).stats("random", "return")
    beat = sorted(a for a, c in e2.items() if _ret(c)["ci_low"] > rnd["ci_high"])
    if any(not a.endswith("_her") for a in beat):
        verdict = VERDICTS[1]
    elif len(e2) == len(ALGO_ORDER):
        verdict = VERDICTS[0] if set(beat) == {"sac_her", "td3_her"} else VERDICTS[1]
    else:
        verdict = VERDICTS[3]
    evidence = (
        f"random {rnd['mean']:.3f} (CI high {rnd['ci_high']:.3f}); beating it (return CI above "
        f"the random CI): {', '.join(beat) or 'none'}; {len(e2)} of 9 Env2 cells"
    )
    return claim, verdict, evidence


def _her_destabilises(e1: dict, e2: dict) -> tuple[str, str, str]:
    claim = "HER destabilises training (SAC+HER, TD3+HER vs SAC, TD3)"
    pairs = [
        (b, f"{b}_her", d) for d in (e1, e2) for b in ("sac", "td3") if b in d and f"{b}_her" in d
    ]
    if len(pairs) < 4:
        return claim, VERDICTS[3], f"{len(pairs)} of 4 base/HER pairs finished"
    worse = [drawdown(d[h].curves) > drawdown(d[b].curves) for b, h, d in pairs]
    verdict = VERDICTS[0] if all(worse) else VERDICTS[1]
    text = "; ".join(
        f"{h} {drawdown(d[h].curves):.3f} vs {b} {drawdown(d[b].curves):.3f}" for b, h, d in pairs
    )
    return claim, verdict, "largest fall of the training return: " + text


FINDINGS = (
    _best_env1_return,
    _td3_most_precise,
    _most_sample_efficient,
    _only_her_beats_random,
    _her_destabilises,
)
"""The study's findings, in its order: each ``(e1, e2) -> (claim, verdict, evidence)`` over
the cells of Env1 and Env2 by algorithm."""
FROM_CURVES = (_most_sample_efficient, _her_destabilises)
"""Findings computed from training curves, which an ablation file does not hold."""


@dataclass
class Ablation:
    """An ablation file (``bench/study_ablation.py``): a cell retrained with ``overrides``."""

    name: str  # the file's stem
    cell: str
    overrides: dict
    record: dict

    def applied_to(self, cell: Cell) -> Cell:
        """``cell`` with the ablation's per-seed evaluation in every mode it has, no curves."""
        modes = {m: r["per_seed"] for m, r in self.record["ablation"].items() if "per_seed" in r}
        return replace(cell, eval={**cell.eval, **modes}, curves={})


def load_ablations(results: Path) -> list[Ablation]:
    """The ablation files under ``results/ablation/``, by name."""
    out = []
    for path in sorted((Path(results) / ABLATION_DIR).glob("*.json")):
        a = json.loads(path.read_text())
        out.append(Ablation(path.stem, a["cell"], a["overrides"], a))
    return out


def findings(cells: list[Cell], ablations: list[Ablation] = ()) -> list[tuple[str, str, str]]:
    """The study's findings, each ``(claim, verdict, evidence)``, computed from the cells.

    A finding the cells contradict is *explained* where one ablation of a cell it reads, put in
    that cell's place (values replaced, nothing else), makes the same computation hold: the
    ablation is named and its evidence given beside the committed cells'. Findings read from
    training curves (``FROM_CURVES``) are not re-computed: ablation files hold no curves.
    """

    def by_env(cells):
        return tuple({c.algo: c for c in cells if c.env == env} for env in ENV_LABELS)

    out = []
    for finding in FINDINGS:
        claim, verdict, evidence = finding(*by_env(cells))
        if verdict == VERDICTS[1] and finding not in FROM_CURVES:
            for a in ablations:
                if not any(c.name == a.cell for c in cells):
                    continue
                swapped = [a.applied_to(c) if c.name == a.cell else c for c in cells]
                _, then, then_evidence = finding(*by_env(swapped))
                if then.startswith(VERDICTS[0]):
                    changed = ", ".join(f"{k}={_short(v)}" for k, v in a.overrides.items())
                    verdict = (
                        f"{VERDICTS[2]} (the committed cells contradict it; it holds with {a.name})"
                    )
                    evidence += f"; with {a.cell} at {changed} ({a.name}): {then_evidence}"
                    break
        out.append((claim, verdict, evidence))
    return out


def _source(c: Cell, rel: str) -> str:
    """Where an ``mjx`` cell's settings came from and what they were measured against."""
    cfg = c.config
    profile = cfg.get("cpu_profile") or {}
    scale = (
        f"with the CPU profile of train/platform.py on top "
        f"(`{', '.join(f'{k}={_short(v)}' for k, v in profile.items())}`)"
        if profile
        else "no CPU profile (CPU-sized already)"
        if cfg.get("platform") == "cpu"
        else f"platform {cfg.get('platform')}"
    )
    notes = " / ".join(cfg.get("settings_notes") or []) or "no comment in the file"
    steps, asked = c.eval["steps_per_seed"], c.eval["steps_asked"]
    return (
        f"- **{c.name}**: `{cfg['settings_file']}` (observation `{c.eval['obs']}`), {scale}; "
        f"{steps:,} steps / seed ({100.0 * (steps - asked) / asked:+.2f} % of the {asked:,} "
        "asked: whole chunks); "
        f"[config.json]({rel}/{MJX_DIR}/{c.name}/config.json) holds the resolved config. "
        f"*Measured against (the file's comments):* {notes}\n"
    )


def _listed(values) -> str:
    return ", ".join(f"`{v}`" for v in sorted(set(values))) or "–"


def mjx_section(mjx: list[Cell], rel: str) -> list[str]:
    """The ``mjx`` family's own section: protocol, provenance, sources, other mode, phase
    times (their total: the family's cost) and the per-seed table."""
    phases, total = phase_table(mjx)
    seeds = "/".join(str(s) for s in sorted({len(c.eval["seeds"]) for c in mjx})) or "0"
    episodes = "/".join(f"{n:,}" for n in sorted({c.eval["episodes"] for c in mjx})) or "–"
    done = {c.name for c in mjx}
    missing = [f"{a}_{e}" for e in ("env1", "env2") for a in ALGO_ORDER if f"{a}_{e}" not in done]
    lines = [
        f"\n## {MJX}: the bundled settings, untuned — {len(mjx)} of {CELLS} cells at "
        f"{seeds} seeds\n\n",
        f"Rows labelled **{MJX}** (in Tables 1–2 and here) train what `mjx-reach train --algo A "
        "--env E` resolves: the bundled `train/hparams/<algo>.yaml` with its default "
        "observation (goal-aware on Env2; on Env1, whose goal is fixed, the on-policy agents' "
        "is the study's `paper`) and, on a CPU, the CPU profile of train/platform.py on top; "
        "nothing tuned. Steps per seed are each cell's bundled budget (below), as `make train` "
        "runs it, not the study's 200,000: issue 32 judges the bundled settings as `make train` "
        f"runs them. Seeds trained in one program; {episodes} evaluation episodes per seed on "
        "the goals of one evaluation seed, deterministic (the policy the robot runs; the "
        "on-policy agents also stochastic, below), the random policy on the same goals. "
        "The study's −d² return, as in Tables 1–2.\n\n",
        f"- Commit(s): {_listed(c.config['commit'] for c in mjx)}\n",
        f"- Command(s): {_listed(command_of(c) for c in mjx)}\n",
        "- Device(s) of the phases: "
        f"{', '.join(sorted({r['device'] for c in mjx for r in c.phases})) or '–'}\n",
        f"- Total wall time of this family's phases, each on the device named: "
        f"{total / 60:.1f} min\n",
        f"- Not run yet: {', '.join(missing) or 'none'}\n\n",
        "### Settings and what they were measured against\n\n",
        "".join(_source(c, rel) for c in mjx) or "*No cell finished yet.*\n",
        "\n### The on-policy agents, stochastic\n\n",
        other_mode_table(mjx),
        "\n### Phase times\n\n",
        phases,
        "\n### Per-seed results\n\n",
        per_seed_table(mjx),
    ]
    return lines


def _sb3_source(c: Cell, rel: str) -> str:
    """A row's SB3 class, steps and the translated keywords (the study cell's pinned settings
    and tuned values in SB3's terms)."""
    sb3 = c.config["sb3"]
    keywords = ", ".join(f"{k}={_short(v)}" for k, v in sorted(sb3["keywords"].items()))
    tuned = ", ".join(f"{k}={_short(v)}" for k, v in sorted(c.config["tuned"].items())) or "–"
    return (
        f"- **{c.name}** (`{sb3['class']}`, study cell `{c.config['settings_file']}`, tuned "
        f"values {tuned} from `{c.config['tuned_source']}`): {sb3['steps']}; keywords "
        f"`{keywords}`; [config.json]({rel}/{SB3_DIR}/{c.name}/config.json) holds the "
        "field-by-field translation.\n"
    )


def _sb3_deviations(sb3: list[Cell]) -> list[str]:
    """Each row's recorded deviations (``config.json`` ``sb3.deviations``): those every row
    shares once, then each row's own."""
    lists = [c.config["sb3"]["deviations"] for c in sb3]
    if not lists:
        return ["*No row finished yet: each row's config.json lists its deviations.*\n"]
    shared = [d for d in lists[0] if all(d in x for x in lists)]
    lines = [f"- Every row: {d}\n" for d in shared]
    for c, devs in zip(sb3, lists, strict=True):
        lines += [f"- {c.name}: {d}\n" for d in devs if d not in shared]
    return lines


def stale_tunings(sb3: list[Cell], cells: list[Cell]) -> list[str]:
    """The ``sb3`` rows trained on other tuned values than their study cell's committed
    ``tune.json`` holds now (the cell was tuned again after the row ran), with both sets."""
    tuned = {c.name: c.tune.get("best_params") for c in cells if c.tune}
    return [
        f"{c.name} (trained on {c.config['tuned']}; {c.name[4:]} now holds {tuned[c.name[4:]]})"
        for c in sb3
        if c.name[4:] in tuned and c.config.get("tuned") != tuned[c.name[4:]]
    ]


def sb3_section(sb3: list[Cell], rel: str, cells: list[Cell]) -> list[str]:
    """The ``sb3`` family's own section: protocol, seeds, CPU time (apart from the study's),
    rows not run yet, rows on an earlier tuning, keywords, deviations, the other mode, phase
    times and per-seed rows."""
    phases, total = phase_table(sb3)
    rows = [f"sb3_{a}_env{i}" for i, env in enumerate(SB3_ROWS, 1) for a in SB3_ROWS[env]]
    done = {c.name for c in sb3}
    missing = [r for r in rows if r not in done]
    learn = sum(c.eval["train_wall_s"] for c in sb3)
    seeds = ", ".join(f"{c.name} {len(c.eval['seeds'])}" for c in sb3) or "–"
    return [
        f"\n## {SB3}: Stable-Baselines3 on the study cells — {len(sb3)} of {len(rows)} rows\n\n",
        f"Rows labelled **{SB3}** are Stable-Baselines3 (sb3-contrib for TRPO) trained by us, "
        "not numbers of the paper (which ran Stable-Baselines 2). Each row takes its study "
        "cell's pinned settings (`train/study_cells/<algo>_<env>.yaml`) and that cell's tuned "
        "values (its `tune.json` beside it), translated field by field into SB3's keywords "
        "(`train/study_sb3.py`); a field SB3 has no keyword for is held at SB3's behaviour or "
        "listed as a deviation below. 200,000 steps per seed, rounded up to SB3's whole "
        "blocks. Seeds: 10 for A2C, PPO and TRPO (Env1 and Env2), 3 for SAC+HER (Env2 only). "
        "Training runs on the Gymnasium env's MuJoCo C backend (kinematic mode), one "
        "single-threaded torch process per seed on the CPU; the evaluation plays the exported "
        "policies on the MJX env on the study family's goals and metrics, the study's rule "
        "for the mode in Tables 1–2 (the other mode below).\n\n",
        f"- Commit(s): {_listed(c.config['commit'] for c in sb3)}\n",
        f"- Command(s): {_listed(command_of(c) for c in sb3)}\n",
        f"- Seeds per row: {seeds}\n",
        "- Device(s) of the phases: "
        f"{', '.join(sorted({r['device'] for c in sb3 for r in c.phases})) or '–'}\n",
        "- CPU time, not part of the study protocol's 3 h target (its phases are above): "
        f"the seeds' `learn()` wall times summed over every seed of every row (eval.json "
        f"`train_wall_s`) {learn / 60:.1f} min; this family's phases as they ran (seed "
        f"processes side by side, phases.jsonl) {total / 60:.1f} min\n",
        f"- Not run yet: {', '.join(missing) or 'none'}\n",
        "- Rows on an earlier tuning of their study cell (to run again): "
        f"{'; '.join(stale_tunings(sb3, cells)) or 'none'}\n\n",
        "### Settings in SB3's keywords\n\n",
        "".join(_sb3_source(c, rel) for c in sb3) or "*No row finished yet.*\n",
        "\n### Deviations from the study cells (recorded in each row's config.json)\n\n",
        *_sb3_deviations(sb3),
        "\n### The other evaluation mode\n\n",
        other_mode_table(sb3),
        "\n### Phase times\n\n",
        phases,
        "\n### Per-seed results\n\n",
        per_seed_table(sb3),
    ]


"""Where ``bench/study_ablation.py``'s files go, under the results directory."""


def ablation_section(results: Path, rel: str) -> list[str]:
    """A study cell retrained with some tuned values replaced, beside the committed cell, in
    the cell's primary mode (``bench/study_ablation.py`` writes ``<results>/ablation/*.json``)."""
    ablations = load_ablations(results)
    if not ablations:
        return []
    headers = ["Cell", "Replaced", "Mode", "Seeds", "Return ablated", "Return as committed"]
    headers += [f"SR@{r} ablated / committed" for r in ("50", "20", "5")]
    headers += ["Train s", "Device", "Raw file"]
    body = []
    for ab in ablations:
        a = ab.record
        mode = a["primary_mode"]
        new, old = a["ablation"][mode]["stats"], a["committed"][mode]
        replaced = ", ".join(f"{k}={_short(v)}" for k, v in ab.overrides.items())
        file = f"{ab.name}.json"
        body.append(
            [ab.cell, replaced, mode, str(a["seeds"]), fmt_stats(new["return"], "return", True)]
            + [fmt_stats(old["return"], "return", True)]
            + [
                f"{fmt(new[k]['mean'], k)} / {fmt(old[k]['mean'], k)}"
                for k in ("success_50mm", "success_20mm", "success_5mm")
            ]
            + [f"{a['train_s']:.0f}", a["device"], f"[{file}]({rel}/{ABLATION_DIR}/{file})"]
        )
    return [
        "\n## Ablations: a cell retrained with some tuned values replaced\n\n",
        "Same settings file, seeds, steps and evaluation as the cell; only the named values "
        "differ (`bench/study_ablation.py`). They test a cause of a gap to the paper; a finding "
        "they turn from contradicted to holding is marked *explained* above.\n\n",
        markdown_table(headers, body),
    ]


def study_report(results, out_md) -> Path:
    """Write the page ``out_md`` from the raw files of ``results`` only (the ``mjx`` family's
    under ``results/mjx``, the ``sb3`` family's under ``results/sb3``)."""
    results, out_md = Path(results), Path(out_md)
    cells = load_cells(results)
    mjx = load_cells(results / MJX_DIR)
    sb3 = load_cells(results / SB3_DIR)
    seeds = sorted({len(c.eval["seeds"]) for c in cells})
    commits = sorted({c.config["commit"] for c in cells})
    commands = sorted({command_of(c) for c in cells})
    phases, total = phase_table(cells)
    devices = sorted({r["device"] for c in cells for r in c.phases})
    n_seeds = "/".join(str(s) for s in seeds) or "0"
    rel = results.name
    lines = [
        "<!-- Written by `mjx-reach study` from the raw files under "
        f"{rel}/ (`mjx-reach study --report-only` rebuilds it). -->\n",
        f"# The study's protocol on mjx-reach: {len(cells)} of {CELLS} cells at "
        f"{n_seeds} seeds\n\n",
        f"Rows labelled **{OURS}** are ours with the study's protocol; rows labelled "
        f"**{MJX}** are ours with our bundled settings and rows labelled **{SB3}** are "
        "Stable-Baselines3 run by us on the study cells' settings (each their own section, "
        f"below); rows labelled *{PAPER}* are the study's printed "
        "Tables 1–2 (Aumjaud et al. 2020). Ours: mean ± sample std (ddof = 1) over seeds with "
        "a 95 % percentile bootstrap CI (10,000 resamples, seeded) for the return; the "
        "study's numbers are 10-seed means. Returns are the study's −d² summed over each "
        "100-step episode (never ended early, as the study's code); 100 evaluation episodes "
        "per seed on the goals of one evaluation "
        "seed. *Eval*: the study's rule — on-policy agents (A2C, ACKTR, PPO, TRPO) "
        "stochastic, off-policy agents deterministic; the other mode is in its own table.\n\n",
        "## Provenance\n\n",
        f"- Commit(s): {', '.join(f'`{c}`' for c in commits) or '–'}\n",
        f"- Command(s): {', '.join(f'`{c}`' for c in commands) or '–'}\n",
        f"- Device(s) of the phases: {', '.join(devices) or '–'}\n",
        f"- Total wall time of the study protocol's phases, each on the device named: "
        f"{total / 60:.1f} min\n",
        f"- Elapsed while at least one of them ran (cells side by side, `--jobs`, count "
        f"once): {elapsed_s(cells) / 60:.1f} min\n\n",
    ]
    for i, env in enumerate(ENV_LABELS, start=1):
        lines += [f"## Table {i} — {ENV_LABELS[env]}\n\n", main_table(cells, env, mjx, sb3), "\n"]
    lines += [
        "*RT@X ours / study def.*: ours is the 1-based step of first reach averaged over the "
        "successful episodes; *study def.* is the study's (see Deviations). Train s / seed: "
        "the batched run's wall time over its seeds (the whole run's in brackets); for the "
        f"{SB3} rows the mean of the seeds' `learn()` wall times, one CPU process per seed "
        "(their sum in brackets); the study ran one seed per process on two V100s.\n\n",
        "## The other evaluation mode\n\n",
        other_mode_table(cells),
        "\n## The study's findings, checked\n\n",
        "Each verdict is computed from the committed cells: *holds*, *contradicted*, *not yet "
        "measurable* (cells missing) or *explained* — contradicted, with the cause measured: a "
        "tie within the CIs at 10 seeds, or an ablation (next section) that, put in its "
        "cell's place, makes the same computation hold. Findings 3 and 5 are read from "
        "training curves, which ablation files do not keep.\n\n",
    ]
    verdicts = findings(cells, load_ablations(results))
    lines += [f"{i}. *{c}* — **{v}**: {e}.\n" for i, (c, v, e) in enumerate(verdicts, start=1)]
    lines += ablation_section(results, rel)
    lines += ["\n## Deviations from the paper\n\n"]
    lines += [f"- {d}\n" for d in DEVIATIONS]
    differ = sb2_differences(cells)
    lines += ["\n### Untuned settings that differ from SB2's defaults\n\n"]
    lines += [
        markdown_table(["Field", "Ours", "SB2 (keyword = default)", "Cells"], differ)
        if differ
        else "*Every finished cell's untuned fields are SB2's defaults.*\n"
    ]
    lines += ["\n## Settings per cell\n\n", config_table(cells, rel)]
    lines += ["\n## Tuning (Optuna TPE + median pruner)\n\n", tuning_table(cells)]
    if cells and cells[0].tune:
        t = cells[0].tune
        lines.append(
            f"\nSampler: {t['sampler']}; pruner: {t['pruner']}; {t['objective']}. Wall s: the "
            "time in which at least one of the cell's trials ran, summed over every session a "
            "resumed tuning took (rounds a killed process left unfinished are not counted).\n"
        )
    lines += ["\n## Phase times\n\n", phases]
    lines += ["\n## Per-seed results\n\n", per_seed_table(cells)]
    lines += mjx_section(mjx, rel)
    lines += sb3_section(sb3, rel, cells)
    out_md.parent.mkdir(parents=True, exist_ok=True)
    out_md.write_text("".join(lines))
    return out_md
