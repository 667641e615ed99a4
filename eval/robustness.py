"""Sim-to-real robustness table: runs evaluated on nominal MJX, randomised MJX, PyBullet and the
servo emulator (``mjx-reach robustness --runs "A B"``, ``make robustness``).

Every run is played in four settings, with the same episode goals where the setting allows:

* ``mjx``: the MJX env with every domain randomisation off (what the policy's own settings
  turn on is removed), so runs trained with and without randomisation meet the same env;
* ``mjx_dr``: the MJX env under ``PRESET`` (plus ``PHYSICS_PRESET`` in position mode), one
  draw per episode;
* ``pybullet``: the nominal Gymnasium env on PyBullet in position mode (no randomisation there);
* ``emulator``: ``hardware.runner.Runner`` against ``hardware.emulator.Emulator`` (its socket) —
  the real robot-PC path: positions read as servo ticks (quantisation), goals written as
  ticks, servos moving at a finite speed, and ``latency`` control steps of action delay.

Columns: return and success ratio at 20/10/5 mm (mean over seeds), and the drop of SR@10 mm from
``mjx`` to ``emulator`` — the issue's target is that randomisation halves that drop.
"""

from __future__ import annotations

import csv
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import mjx_reach
from eval.evaluate import Run, gym_env, load_run, stacked_policies
from eval.rollout import EVAL_SEED, episode_goals, gym_episodes, scoring_options, stacked_rollouts
from hardware.config import RobotConfig
from hardware.emulator import Emulator
from hardware.metrics import over_seeds
from hardware.runner import Runner

SETTINGS = ("mjx", "mjx_dr", "pybullet", "emulator")
METRICS = (
    ("return", "Return"),
    ("success_50mm", "SR@50"),
    ("success_20mm", "SR@20"),
    ("success_10mm", "SR@10"),
    ("success_5mm", "SR@5"),
)
PRESET = {
    "quantize": True,
    "latency": 2,
    "obs_noise": 0.003,
    "joint_offset": 0.01,
    "backlash": 0.005,
}
"""Sensor and bus randomisation of the ``mjx_dr`` column (both dynamics modes)."""
PHYSICS_PRESET = {
    "rand_kp": 0.2,
    "rand_kv": 0.2,
    "rand_friction": 0.02,
    "rand_armature": 0.2,
    "rand_mass": 0.2,
}
"""Added to ``PRESET`` for policies trained in position mode."""
EMULATOR = RobotConfig(
    latency_timer_ms=100.0, rate_hz=1.0, moving_speed=5.0, reset_timeout=500.0, rate_tolerance=5.0
)
EMULATOR_SPEEDUP = 50.0
"""Emulator settings: a 1 Hz config whose loop runs on a 50x clock (a 20 ms real period, so a
few episodes take seconds), servos fast enough to track a step (5 rad/s: 0.1 rad a period),
202 ms packet timeouts (two tries fit the config's period) so a busy CPU does not read as a
lost servo, 10 s real to reach the reset pose, and a rate check that only stops a loop 6x
too slow (a 20 ms real period cannot hold ±10 % on a loaded CPU); the bus is the emulator's
socket (a pty's kernel worker stalls under load)."""


class DelayedPolicy:
    """A policy whose actions reach the arm ``steps`` control steps late (zeros before)."""

    def __init__(self, policy, steps: int):
        self._policy, self._queue = policy, [np.zeros(policy.action_size)] * steps

    def __getattr__(self, name):
        return getattr(self._policy, name)

    def act(self, obs) -> np.ndarray:
        self._queue.append(self._policy.act(obs))
        return self._queue.pop(0)


class _GoalRunner(Runner):
    """The robot-PC runner playing a given list of goals (the simulators' episode goals)."""

    def __init__(self, *args, goals, **kwargs):
        super().__init__(*args, **kwargs)
        self._goals = iter(goals)

    def goal(self) -> np.ndarray:
        return np.asarray(next(self._goals), dtype=np.float64)


def _options(run: Run, randomized: bool) -> tuple[str, dict]:
    """Env name and options of a setting: the run's own, randomisation off, preset on top."""
    name, options = scoring_options(run.env)
    config = mjx_reach.env_config(name, **options).nominal()
    if randomized:
        preset = {**PRESET, **(PHYSICS_PRESET if config.dynamics == "position" else {})}
        config = replace(config, **preset)
    return name, config.to_dict()


def mjx_metrics(run: Run, randomized: bool, episodes: int, eval_seed: int) -> dict[int, dict]:
    """Per-seed metrics on the MJX env, every seed and episode in one compiled call."""
    name, options = _options(run, randomized)
    params, act = stacked_policies(run.name, run.policies)
    rollouts = stacked_rollouts(mjx_reach.make(name, **options), act, params, episodes, eval_seed)
    return dict(zip(run.seeds, rollouts.metrics(), strict=True))


def pybullet_metrics(run: Run, episodes: int, eval_seed: int) -> dict[int, dict]:
    """Per-seed metrics on the nominal PyBullet env in position mode (physics tracking the
    targets), on the MJX episodes' goals."""
    from mjx_reach.gym_env import SUPPORTED_OPTIONS

    name, options = _options(run, False)
    goals = episode_goals(mjx_reach.make(name, **options), episodes, eval_seed)
    supported = {k: v for k, v in options.items() if k in SUPPORTED_OPTIONS}
    supported["dynamics"] = "position"  # the servos as PyBullet motors, whatever it trained on
    env = gym_env({"name": name, **supported}, "pybullet")
    try:
        return {
            s: gym_episodes(env, lambda o, p=p: p.act(o), goals, eval_seed).metrics()
            for s, p in zip(run.seeds, run.policies, strict=True)
        }
    finally:
        env.close()


def emulator_metrics(run: Run, episodes: int, latency: int, eval_seed: int) -> dict[int, dict]:
    """Per-seed metrics of the robot-PC runner on the emulated servo bus."""
    name, options = _options(run, False)
    goals = episode_goals(mjx_reach.make(name, **options), episodes, eval_seed)
    goal_mode = options["goal"]
    config = replace(EMULATOR, fixed_goal=tuple(options["fixed_goal"]))
    out = {}
    for seed, policy in zip(run.seeds, run.policies, strict=True):
        with Emulator.for_config(config, transport="socket") as emu:
            runner = _GoalRunner(
                config,
                DelayedPolicy(policy, latency),
                goal_mode,
                emu.path,
                goals=goals,
                out=lambda _: None,
                clock=lambda: EMULATOR_SPEEDUP * time.monotonic(),
            )
            summary = runner.run(episodes)
        out[seed] = {"return": summary["return"], **{k: summary[k] for k, _ in METRICS[1:]}}
    return out


def robustness(
    run_dirs,
    episodes: int = 100,
    emulator_episodes: int = 5,
    latency: int = 1,
    eval_seed: int = EVAL_SEED,
) -> list[dict]:
    """One row per run: mean over seeds of every ``METRICS`` entry in every ``SETTINGS`` one."""
    rows = []
    for run_dir in run_dirs:
        run = load_run(run_dir)
        t0 = time.perf_counter()
        per_setting = {
            "mjx": mjx_metrics(run, False, episodes, eval_seed),
            "mjx_dr": mjx_metrics(run, True, episodes, eval_seed),
            "pybullet": pybullet_metrics(run, episodes, eval_seed),
            "emulator": emulator_metrics(run, emulator_episodes, latency, eval_seed),
        }
        name, options = scoring_options(run.env)
        randomized = mjx_reach.env_config(name, **options).randomized
        row = {
            "run": run.name,
            "algorithm": run.algorithm,
            "randomized": randomized,
            "seeds": len(run.seeds),
            "eval_s": 0.0,
        }
        for setting, per_seed in per_setting.items():
            mean, _ = over_seeds(per_seed)
            for key, _ in METRICS:
                row[f"{setting}/{key}"] = mean[key]
        row["drop_sr10"] = row["mjx/success_10mm"] - row["emulator/success_10mm"]
        row["eval_s"] = time.perf_counter() - t0
        rows.append(row)
    return rows


def markdown(rows: list[dict], latency: int) -> str:
    """The table, and for each randomised run the ratio of its SR@10 drop to a nominal run's."""
    head = ["Run", "DR"] + [f"{s} {h}" for s in SETTINGS for _, h in METRICS] + ["ΔSR@10"]
    lines = [
        f"## Robustness (emulator: servo ticks, {latency}-step action latency)",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for r in rows:
        cells = [r["run"], "yes" if r["randomized"] else "no"]
        cells += [
            f"{r[f'{s}/{k}']:.3f}" if k == "return" else f"{r[f'{s}/{k}']:.2f}"
            for s in SETTINGS
            for k, _ in METRICS
        ]
        lines.append("| " + " | ".join(cells + [f"{r['drop_sr10']:.2f}"]) + " |")
    nominal = [r for r in rows if not r["randomized"]]
    for r in (r for r in rows if r["randomized"] and nominal):
        base = nominal[0]["drop_sr10"]
        ratio = r["drop_sr10"] / base if base > 0 else float("nan")
        lines.append(
            f"\n{r['run']}: SR@10 drop {r['drop_sr10']:.2f} vs {base:.2f} without randomisation "
            f"({nominal[0]['run']}): ratio {ratio:.2f} (target ≤ 0.5)"
        )
    return "\n".join(lines) + "\n"


def write_robustness(rows: list[dict], out: Path, latency: int) -> tuple[Path, Path]:
    """``robustness.csv`` and ``robustness.md`` in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = out / "robustness.csv", out / "robustness.md"
    with open(csv_path, "w", newline="") as f:
        writer = csv.DictWriter(f, list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    md_path.write_text(markdown(rows, latency))
    return csv_path, md_path
