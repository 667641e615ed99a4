"""The study pipeline (bench/benchmark_study.py, eval/study_report.py): tuned cells, the same
numbers on a rerun with the same seeds, resuming per phase, the report and its findings."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import bench_scripts
import numpy as np
import pytest
import yaml

from eval import study_report


def _bench():
    return bench_scripts.load("benchmark_study")


def _run(tmp: Path, *extra: str) -> int:
    out = str(tmp / "docs" / "results.md")
    argv = [
        "--tiny",
        "--algos",
        "ppo",
        "--envs",
        "env1",
        "--families",
        "study",
        "--runs-dir",
        str(tmp / "runs"),
        "--out",
        out,
        *extra,
    ]
    return _bench().main(argv)


def _phases(run_dir: Path) -> list[str]:
    return [json.loads(x)["phase"] for x in (run_dir / "phases.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    """One tiny study cell (PPO, Env1, 2 tuning trials, 2 seeds), run once."""
    tmp = tmp_path_factory.mktemp("study_cell")
    assert _run(tmp) == 0
    return tmp


def test_tuning_provenance_and_training_use_the_best_trial(cell):
    run_dir = cell / "runs" / "ppo_env1_paper"
    tune_dir = cell / "runs" / "tune" / "ppo_env1_paper"
    tune = json.loads((tune_dir / "tune.json").read_text())
    assert tune["trials"] == 2 and tune["sampler"] == "TPE" and tune["pruner"] == "median"
    assert tune["fixed"]["reward"] == "dense" and tune["fixed"]["num_envs"] == 16  # tiny sizes
    best = yaml.safe_load((tune_dir / "best.yaml").read_text())["WidowxReach-Fixed-v0"]
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["algo_config"]["learning_rate"] == pytest.approx(best["learning_rate"])
    assert summary["env_options"]["reward"] == "dense" and summary["obs"] == "paper"
    assert _phases(tune_dir) == ["tune"] and _phases(run_dir) == ["train", "eval", "best"]


def test_rerun_with_the_same_seeds_gives_the_same_numbers(cell, tmp_path):
    """Deterministic: the whole cell (tuning included) again in a fresh directory."""
    assert _run(tmp_path) == 0
    a, b = (
        json.loads((d / "runs" / "ppo_env1_paper" / "eval_mjx.json").read_text())
        for d in (cell, tmp_path)
    )
    assert a["per_seed"] == b["per_seed"] and a["random"] == b["random"]
    ta, tb = (
        json.loads((d / "runs" / "tune" / "ppo_env1_paper" / "tune.json").read_text())
        for d in (cell, tmp_path)
    )
    assert ta["best_params"] == tb["best_params"] and ta["best_value"] == tb["best_value"]


def test_a_cut_off_cell_resumes_at_the_missing_phase(cell, tmp_path):
    import shutil

    shutil.copytree(cell / "runs", tmp_path / "runs")
    run_dir = tmp_path / "runs" / "ppo_env1_paper"
    before = (run_dir / "summary.json").read_text()
    (run_dir / "eval_mjx.json").unlink()
    (run_dir / "best.json").unlink()
    assert _run(tmp_path) == 0
    assert _phases(run_dir) == ["train", "eval", "best", "eval", "best"]
    assert (run_dir / "summary.json").read_text() == before  # training was not repeated
    assert (run_dir / "best_policy.npz").is_file()


def test_time_limit_starts_no_phase(tmp_path, capsys):
    assert _run(tmp_path, "--time-limit", "0") == 1
    assert "time limit: stopping before ppo_env1_paper" in capsys.readouterr().out


def test_report_tables_csv_and_findings(cell):
    md = (cell / "docs" / "results.md").read_text()
    assert "#### Table 1 — Env1 (fixed goal)" in md and "| study PPO | 10 | -0.140 |" in md
    assert "Train s / seed (amortised)" in md and "RT@5mm" in md and "| **random** | 2 |" in md
    assert "## The study's findings, checked" in md and "TD3 and TRPO" in md
    assert "](results/curves_study_env1.png)" in md
    with open(cell / "docs" / "results" / "results.csv", newline="") as f:
        (row,) = list(csv.DictReader(f))
    assert row["family"] == "study" and row["seeds"] == "2"
    assert float(row["amortised_wall_s_mean"]) == pytest.approx(float(row["train_wall_s_mean"]) / 2)
    raw = json.loads((cell / "docs" / "results" / "results.json").read_text())
    assert sorted(raw["cells"][0]["per_seed"]) == ["0", "1"]


def test_sample_efficiency_and_drawdown_measures():
    steps = np.arange(1, 201) * 100.0
    rising = {"env_steps": steps, "success_50mm": np.linspace(0, 1, 200)}
    curves = {0: rising, 1: rising}
    # the rolling-50 mean of a ramp trails it by 24.5 rows: 0.9 is reached at row 204 -> never
    # within 200 rows of a 0→1 ramp, but within a ramp that ends at 1.2
    assert np.isnan(study_report.steps_to(curves, "success_50mm", 0.9))
    steeper = {0: {"env_steps": steps, "success_50mm": np.linspace(0, 1.2, 200)}}
    hit = study_report.steps_to(steeper, "success_50mm", 0.9)
    assert 15_000 < hit < 20_000
    up_down = np.concatenate([np.linspace(-3, -1, 100), np.full(100, -1.0), np.full(100, -2.0)])
    fall = study_report.drawdown({0: {"return": up_down}})
    assert fall == pytest.approx(1.0)  # the rolling mean's best, -1, back down to -2
    assert study_report.drawdown({0: {"return": np.linspace(-3, -1, 200)}}) == 0.0
