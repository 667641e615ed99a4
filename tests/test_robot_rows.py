"""eval.robot: the study's best-seed rule and the Env3/Env4 tables from robot runner logs."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from test_hardware_runner import FAST, fast_clock, make_policy

from eval.report import COLUMNS
from eval.robot import (
    RobotLogError,
    append_robot_tables,
    best_seed,
    robot_markdown,
    robot_rows,
)
from hardware.emulator import Emulator
from hardware.runner import Runner


def write_run(run_dir, returns):
    for seed in returns:
        (run_dir / f"seed_{seed}").mkdir(parents=True)
        (run_dir / f"seed_{seed}" / "policy.npz").write_bytes(b"x")
    evals = {str(k): {"return": v, "success_20mm": 0.5} for k, v in returns.items()}
    (run_dir / "summary.json").write_text(json.dumps({"eval": evals}))


def test_best_seed_is_the_highest_return(tmp_path, capsys):
    write_run(tmp_path / "r", {0: -0.8, 1: -0.21, 2: -0.35})
    best = best_seed(tmp_path / "r")
    assert best["seed"] == 1 and best["return"] == -0.21
    assert best["policy"].endswith("seed_1/policy.npz")
    with pytest.raises(RobotLogError, match="no summary.json"):
        best_seed(tmp_path / "nothing")
    from train.cli import main  # `mjx-reach best RUN`

    assert main(["best", "r", "--runs-dir", str(tmp_path)]) == 0
    assert capsys.readouterr().out.startswith("seed 1 (return -0.2100): ")
    assert main(["best", "nothing", "--runs-dir", str(tmp_path)]) == 2
    assert "error: no summary.json" in capsys.readouterr().err


def test_robot_logs_make_env3_and_env4_rows_in_the_table_layout(tmp_path):
    """Two real runner logs (fixed and random goal) against the emulator, then the tables."""
    logs = []
    for goal in ("fixed", "random"):
        policy = make_policy(tmp_path / f"{goal}.npz", goal=goal, steps=4)
        with Emulator.for_config(FAST, transport="socket") as emu:
            log = tmp_path / f"log_{goal}"
            Runner(
                FAST, policy, goal, emu.path, log_dir=log, clock=fast_clock, out=lambda s: 0
            ).run(2)
        logs.append(log)
    rows = robot_rows(logs + [logs[0]])  # the fixed log twice: mean ± std over two
    assert [r.env[:4] for r in rows] == ["Env3", "Env4"]
    saved = json.loads((logs[1] / "metrics.json").read_text())
    assert rows[1].mean["return"] == pytest.approx(saved["return"])
    assert rows[0].std["return"] == pytest.approx(0.0)
    text = robot_markdown(logs)
    assert "### Table 3 — Env3 — real arm, fixed goal" in text
    assert "### Table 4 — Env4 — real arm, random goal" in text
    header = next(line for line in text.splitlines() if line.startswith("| Algorithm"))
    assert header == "| " + " | ".join(["Algorithm", "Seed"] + [h for _, h in COLUMNS]) + " |"
    returns = []  # the logged return is the mean over episodes of each episode's summed rewards
    for episode in sorted(logs[1].glob("episode_*.csv")):
        with open(episode, newline="") as f:
            returns.append(sum(float(r["reward"]) for r in csv.DictReader(f) if r["reward"]))
    assert len(returns) == 2 and saved["return"] == pytest.approx(np.mean(returns), rel=1e-6)
    md = tmp_path / "results.md"
    md.write_text("### Table 1 — Env1\n")
    append_robot_tables(md, logs)
    assert md.read_text().startswith("### Table 1") and "### Table 4 — Env4" in md.read_text()
