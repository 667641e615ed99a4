"""``mjx-reach study`` (train/study.py, eval/study_report.py): pinned cells that no bundled
hyperparameter reaches, the tiny pipeline end to end, resuming per cell, the page rebuilt byte for
byte from the raw files, and the statistics and verdicts it prints."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from eval import study_report
from eval.study import PAPER, paper_row, seed_stats, study_reach_times
from train import cli, config, study
from train.algos import trainer_class
from train.common import make_env
from train.config import parse_set

ENV1, ENV2 = "WidowxReach-Fixed-v0", "WidowxReach-Random-v0"


def _resolved(cell):
    run, cfg = study.resolve_cell(cell, {}, {"seeds": 10, "total_steps": 200_000})
    return run.to_dict(), cfg.to_dict()


def test_every_cell_is_pinned_with_the_studys_sizes():
    """18 files; 8 envs for A2C/ACKTR/PPO and one for the rest; the study's observation, −d²,
    100-step episodes; 200k steps within 1 % and a 10k-step trial of several chunks."""
    cells = study.all_cells()
    assert len(cells) == 18 and all(c.settings_path.is_file() for c in cells)
    for cell in cells:
        run, cfg = study.resolve_cell(cell, {}, {"total_steps": 200_000})
        assert cfg.num_envs == (8 if cell.algo in ("a2c", "acktr", "ppo") else 1), cell.name
        assert run.obs == ("dict" if cell.algo.endswith("_her") else "paper")
        options = run.env_options
        assert options["reward"] == "dense" and options["episode_length"] == 100
        assert options["termination"] is False  # the study's code never ended an episode early
        trainer = trainer_class(cell.algo)(make_env(run.env, run.env_kwargs()), cfg)
        per_chunk = trainer.steps_per_chunk
        steps = -(-200_000 // per_chunk) * per_chunk
        assert abs(steps - 200_000) / 200_000 <= 0.01, (cell.name, steps)
        assert 10_000 // per_chunk >= 4, (cell.name, per_chunk)  # evaluations during a trial


def test_a_bundled_hparams_edit_changes_no_study_cell(tmp_path, monkeypatch):
    """Every numeric and string value of every bundled train/hparams file changed: the study
    cells resolve exactly as before (they read their pinned files only)."""
    before = {c.name: _resolved(c) for c in study.all_cells()}

    def perturb(node):
        if isinstance(node, dict):
            return {k: perturb(v) for k, v in node.items()}
        if isinstance(node, bool) or not isinstance(node, int | float | str):
            return node
        return node * 3 + 1 if not isinstance(node, str) else node + "_changed"

    edited = tmp_path / "hparams"
    edited.mkdir()
    for path in config.HPARAMS_DIR.glob("*.yaml"):
        data = yaml.safe_load(path.read_text()) or {}
        (edited / path.name).write_text(yaml.safe_dump(perturb(data)))
    monkeypatch.setattr(config, "HPARAMS_DIR", edited)
    after = {c.name: _resolved(c) for c in study.all_cells()}
    assert after == before
    ppo = yaml.safe_load((study.CELLS_DIR / "ppo_env1.yaml").read_text())["algo_config"]
    assert before["ppo_env1"][1]["clip_value"] is True and ppo["lr_schedule"] == "constant"


def test_tiny_and_reduced_scales_write_under_runs_unless_out_is_given():
    def out(out=None, tiny=False, **sizes):
        return study.output_dir(out, study.STUDY.scale(tiny=tiny, **sizes)[1], tiny)

    assert out() == Path("docs/results")
    assert out(tiny=True) == Path("runs/study/results")
    assert out(seeds=3) == Path("runs/study/results")
    assert out(Path("docs/results"), tiny=True) == Path("docs/results")


def test_study_reach_time_is_the_last_successful_episodes_zero_based_index():
    d = np.array(
        [
            [0.06, 0.04, 0.01, 0.01],  # within 50 mm from index 1, 20 mm from index 2
            [0.04, 0.03, 0.03, 0.03],  # within 50 mm from index 0
            [0.09, 0.09, 0.09, 0.09],  # never
        ]
    )
    rt = study_reach_times(d, np.array([4, 4, 4]))
    assert rt["reach_time_study_50mm"] == 0.0  # episode 1, the last that ends within 50 mm
    assert rt["reach_time_study_20mm"] == 2.0  # episode 0 only
    assert math.isnan(rt["reach_time_study_5mm"])


def test_seed_stats_sample_std_and_bootstrap_ci():
    x = [1.0, 2.0, 3.0, 4.0]
    s = seed_stats(x)
    assert s["std"] == pytest.approx(np.std(x, ddof=1)) and s["mean"] == 2.5
    assert 1.0 <= s["ci_low"] < 2.5 < s["ci_high"] <= 4.0
    assert seed_stats(x) == s  # seeded: a page rebuilds identically


def test_paper_tables_are_the_printed_ones():
    assert paper_row(ENV1, "ppo")["reach_time_20mm"] == 14.2
    assert paper_row(ENV2, "random")["train_wall_s"] == 132.6
    assert paper_row(ENV1, "ddpg")["reach_time_5mm"] is None  # N/A in the paper
    assert set(PAPER) == {"Env1", "Env2", "Env3", "Env4"} and len(PAPER["Env3"]) == 10


def _cell(algo, env, returns, random_returns=(-1.7, -1.68, -1.66)):
    modes = {
        mode: {str(i): {"return": r, "success_5mm": 0.0} for i, r in enumerate(values)}
        for mode, values in (("deterministic", returns), ("stochastic", returns))
    }
    modes["random"] = {str(i): {"return": r} for i, r in enumerate(random_returns)}
    ev = {"primary_mode": "stochastic" if algo == "ppo" else "deterministic", **modes}
    return study_report.Cell(f"{algo}_x", algo, env, ev, {}, {}, [], {})


def test_a_non_her_agent_above_random_contradicts_finding_4_before_every_cell_is_in():
    beats = _cell("ppo", ENV2, [-1.0, -1.1, -0.9])
    verdicts = {c: v for c, v, _ in study_report.findings([beats])}
    assert verdicts["Only the HER agents beat the random policy on Env2"] == "contradicted"
    assert verdicts["TD3 and TRPO give the best Env1 return"] == "not yet measurable"
    tie = _cell("ppo", ENV2, [-1.9, -1.5, -1.7])
    verdicts = {c: v for c, v, _ in study_report.findings([tie])}
    assert verdicts["Only the HER agents beat the random policy on Env2"] == "not yet measurable"


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """One tiny study cell (PPO, Env1: 2 tuning trials, 2 seeds), run once."""
    tmp = tmp_path_factory.mktemp("study")
    argv = ["study", "--tiny", "--algos", "ppo", "--envs", "env1", "--families", "study"]
    argv += ["--work", str(tmp / "runs")]
    assert cli.main([*argv, "--out", str(tmp / "results")]) == 0
    return tmp, argv


def test_tiny_cell_raw_files(tiny):
    tmp, _ = tiny
    cell = tmp / "results" / "ppo_env1"
    names = {"config.json", "tune.json", "trials.csv", "eval.json", "curves.csv"}
    assert names | {"best_policy.npz", "phases.jsonl"} <= {p.name for p in cell.iterdir()}
    ev = json.loads((cell / "eval.json").read_text())
    assert ev["primary_mode"] == "stochastic" and ev["episodes"] == study.TINY.episodes
    det, sto = ev["deterministic"], ev["stochastic"]
    assert set(det) == set(sto) == set(ev["random"]) == {"0", "1"}
    assert det["0"]["return"] != sto["0"]["return"]  # the sampled actions differ
    assert "reach_time_study_50mm" in det["0"]
    cfg = json.loads((cell / "config.json").read_text())
    tune = json.loads((cell / "tune.json").read_text())
    assert cfg["resolved"]["algo"]["learning_rate"] == pytest.approx(
        tune["best_params"]["learning_rate"]
    )
    assert cfg["settings_file"] == "train/study_cells/ppo_env1.yaml"
    assert cfg["command"].startswith("mjx-reach study --algos ppo --envs env1")
    assert tune["trials"] == 2 and tune["complete"] == 2 and tune["pruned"] == 0  # round 1


def test_rerun_skips_finished_cells_and_report_only_rebuilds_the_page_byte_for_byte(tiny, tmp_path):
    tmp, argv = tiny
    phases = (tmp / "results" / "ppo_env1" / "phases.jsonl").read_text()
    page = (tmp / "results.md").read_bytes()
    assert cli.main([*argv, "--out", str(tmp / "results")]) == 0
    assert (tmp / "results" / "ppo_env1" / "phases.jsonl").read_text() == phases
    fresh = tmp_path / "results"
    shutil.copytree(tmp / "results", fresh)
    assert cli.main(["study", "--report-only", "--out", str(fresh)]) == 0
    assert (tmp_path / "results.md").read_bytes() == page
    text = page.decode()
    assert "# The study's protocol on mjx-reach: 1 of 18 cells at 2 seeds" in text
    assert "| **mjx-reach, study protocol PPO** | stoch. | 2 |" in text
    assert "| study (paper) PPO | study's | 10 | -0.140 |" in text and "## Deviations" in text


def test_a_trained_cell_copied_without_checkpoints_trains_again_before_its_eval(tiny, tmp_path):
    """A session that stopped between a cell's train and eval phases and sent its work
    directory on without the checkpoints (bench/gpu_session.sh drops replay buffers): the
    next one trains the cell again instead of failing its evaluation."""
    tmp, argv = tiny
    work, out = tmp_path / "runs", tmp_path / "results"
    shutil.copytree(tmp / "runs", work)
    shutil.copytree(tmp / "results", out)
    (out / "ppo_env1" / "eval.json").unlink()
    shutil.rmtree(work / "ppo_env1" / "checkpoints")
    argv = [a if a != str(tmp / "runs") else str(work) for a in argv]
    assert cli.main([*argv, "--out", str(out)]) == 0
    ev = json.loads((out / "ppo_env1" / "eval.json").read_text())
    before = json.loads((tmp / "results" / "ppo_env1" / "eval.json").read_text())
    assert ev["stochastic"] == before["stochastic"]  # the same program, trained again
    assert [r["phase"] for r in map(json.loads, (out / "ppo_env1" / "phases.jsonl").open())] == [
        "tune",
        "train",
        "eval",
        "train",
        "eval",
    ]


def test_a_diverged_seed_is_counted_and_named_on_the_page(tiny, tmp_path):
    """A seed frozen by NaN/inf in training (``eval.json``'s ``diverged``) shows in the Seeds
    column and the per-seed table."""
    tmp, _ = tiny
    fresh = tmp_path / "results"
    shutil.copytree(tmp / "results", fresh)
    path = fresh / "ppo_env1" / "eval.json"
    ev = json.loads(path.read_text())
    assert ev["diverged"] == {}  # the tiny cell trained cleanly
    ev["diverged"] = {"1": "actor_loss is not finite at env step 60000"}
    path.write_text(json.dumps(ev))
    assert cli.main(["study", "--report-only", "--out", str(fresh)]) == 0
    text = (tmp_path / "results.md").read_text()
    assert "| **mjx-reach, study protocol PPO** | stoch. | 2 (1 diverged) |" in text
    assert "| 1 (diverged: actor_loss is not finite at env step 60000; frozen there) |" in text


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--algos", "ppo2"], ["unknown study algorithm 'ppo2'", "td3_her"]),
        (["--seeds", "0"], ["--seeds must be ≥ 1"]),
        (["--report-only", "--out", "{tmp}/none"], ["no results directory", "--out"]),
        (["--jobs", "0"], ["--jobs must be ≥ 1"]),
    ],
)
def test_study_refuses_bad_input(tmp_path, capsys, args, words):
    argv = ["study", "--work", str(tmp_path / "runs"), "--out", str(tmp_path / "out")]
    code = cli.main([*argv, *(a.replace("{tmp}", str(tmp_path)) for a in args)])
    err = capsys.readouterr().err
    assert code != 0 and all(w in err for w in words), err
    assert not (tmp_path / "out").exists() and not (tmp_path / "runs").exists()


def test_jobs_runs_each_cell_in_its_own_process_as_it_runs_alone(tiny, tmp_path, capfd):
    """``--jobs 2``: PPO on Env1 and Env2 in two cell processes at once, each pinned to its
    share of the cores and its output relayed under its name; the parent writes the page;
    the Env1 cell scores as the same cell run alone in this process (the ``tiny`` fixture)."""
    tmp, _ = tiny
    out = tmp_path / "results"
    argv = ["study", "--tiny", "--algos", "ppo", "--families", "study", "--jobs", "2"]
    assert cli.main([*argv, "--work", str(tmp_path / "runs"), "--out", str(out)]) == 0
    printed = capfd.readouterr().out
    assert "[ppo_env1] ppo_env1: tune" in printed and "[ppo_env2] ppo_env2: eval" in printed
    for env in ("env1", "env2"):
        command = json.loads((out / f"ppo_{env}" / "config.json").read_text())["command"]
        assert command.startswith(f"mjx-reach study --algos ppo --envs {env} --families study")
        assert command.endswith("--tiny --no-pages")
        parent = json.loads((out / f"ppo_{env}" / "config.json").read_text())["launched_by"]
        assert (
            parent.startswith("mjx-reach study --algos ppo --families study")
            and "--jobs 2" in parent
        )
        phase = json.loads((out / f"ppo_{env}" / "phases.jsonl").read_text().splitlines()[0])
        share = len(study.core_shares(2)[0]) or len(os.sched_getaffinity(0))  # 0: no taskset
        assert phase["device"] == f"cpu ({share} core(s) of {os.cpu_count()})"
    assert "1 of 18 cells" not in (tmp_path / "results.md").read_text()
    assert "2 of 18 cells" in (tmp_path / "results.md").read_text()
    assert f"- Command(s): `{parent}`\n" in (tmp_path / "results.md").read_text()
    alone = json.loads((tmp / "results" / "ppo_env1" / "eval.json").read_text())
    jobs = json.loads((out / "ppo_env1" / "eval.json").read_text())
    for seed in ("0", "1"):
        got, want = jobs["stochastic"][seed]["return"], alone["stochastic"][seed]["return"]
        assert got == pytest.approx(want, rel=1e-4)


def test_core_shares_are_disjoint_until_jobs_outnumber_cores(monkeypatch):
    monkeypatch.setattr(study.shutil, "which", lambda name: "/usr/bin/" + name)
    monkeypatch.setattr(study.os, "sched_getaffinity", lambda pid: {4, 5, 6, 7, 8}, raising=False)
    assert study.core_shares(2) == [{4, 5}, {6, 7}]  # the odd core left out, none shared
    assert study.core_shares(1) == [{4, 5, 6, 7, 8}]
    assert study.core_shares(7) == [{4}, {5}, {6}, {7}, {8}, {4}, {5}]
    monkeypatch.setattr(study.shutil, "which", lambda name: None)
    assert study.core_shares(2) == [set(), set()]  # no taskset: no pinning


def test_jobs_reports_a_cell_whose_process_failed(tmp_path, capfd):
    """A cell process that fails (SB3 rows with no tuned study cells) is named; the study
    exits unfinished and lists the failed cells in the cells' order, whichever ended first."""
    argv = ["study", "--tiny", "--algos", "trpo", "--families", "sb3", "--jobs", "2"]
    code = cli.main([*argv, "--work", str(tmp_path / "runs"), "--out", str(tmp_path / "out")])
    captured = capfd.readouterr()
    assert code == 1
    for env in ("env1", "env2"):
        assert f"[sb3/sb3_trpo_{env}] " in captured.out  # each ran, its error relayed
        assert f"sb3/sb3_trpo_{env} failed (exit 1)" in captured.err
    assert "failed cells: sb3/sb3_trpo_env1, sb3/sb3_trpo_env2" in captured.err


def test_commit_takes_a_cell_that_ran_and_leaves_a_done_one(tiny, tmp_path, monkeypatch):
    """``--commit``: a finished cell is committed with its own seed count and training device;
    a rerun that finds it done commits nothing (it used to retry an empty commit five times)."""
    import subprocess

    tmp, argv = tiny
    repo = tmp_path / "repo"
    shutil.copytree(tmp / "results", repo / "results")
    git = lambda *a: subprocess.run(["git", *a], cwd=repo, capture_output=True, text=True)  # noqa: E731
    git("init", "-q")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "--allow-empty", "-m", "0")
    monkeypatch.chdir(repo)
    for var, value in (("NAME", "t"), ("EMAIL", "t@t")):
        monkeypatch.setenv(f"GIT_AUTHOR_{var}", value)
        monkeypatch.setenv(f"GIT_COMMITTER_{var}", value)
    runner = study.Study(study.TINY, repo / "runs", repo / "results", "cmd", tiny=True, commit=True)
    study.commit_cell(runner, study.Cell("ppo", "env1"), [])
    log = git("log", "--format=%s").stdout.splitlines()
    assert log[0].startswith("study: ppo_env1 at 2 seeds (cpu") and len(log) == 2
    rerun = [a if a != str(tmp / "runs") else str(repo / "runs") for a in argv]
    assert cli.main([*rerun, "--out", "results", "--commit"]) == 0
    assert git("log", "--format=%s").stdout.splitlines() == log


def test_a_diverged_cell_fails_alone_and_the_study_goes_on(tmp_path, monkeypatch, capsys):
    """Training that stops on NaN/inf (the runner's NotFinite, its last finite checkpoint kept)
    marks its cell failed; the next cells still run and the study exits unfinished."""
    from train.runner import NotFinite

    ran = []

    def run_cell(runner, cell):
        ran.append(cell.name)
        if cell.name == "ppo_env1":
            raise NotFinite("seed 7: actor_loss is not finite at env step 60000")
        return False  # the time limit: stop here

    monkeypatch.setattr(study, "run_cell", run_cell)
    request = study.StudyRequest(
        algo_names=["ppo"], family_names=["study"], out=tmp_path / "out", work=tmp_path / "runs"
    )
    assert study.run_study(request) is False
    assert ran == ["ppo_env1", "ppo_env2"]
    err = capsys.readouterr().err
    assert "ppo_env1 failed: NotFinite: seed 7" in err and "failed cells: ppo_env1" in err


def test_a_device_copy_records_the_commit_it_was_given(tmp_path, monkeypatch):
    """A device copy has no .git, or a stale one: the commit given in the environment wins."""
    monkeypatch.delenv("MJX_REACH_COMMIT", raising=False)
    assert (
        study.git_commit().split("+")[0]
        == subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
    )
    monkeypatch.setenv("MJX_REACH_COMMIT", "c0ffee")
    assert study.git_commit() == "c0ffee (MJX_REACH_COMMIT)"
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path.parent))
    monkeypatch.delenv("MJX_REACH_COMMIT")
    assert study.git_commit().startswith("unknown (not a git checkout")


def test_tuning_wall_time_is_the_union_of_the_trials_spans():
    """A tuning resumed in a later session counts both sessions' rounds, not the gap between."""
    from datetime import datetime, timedelta
    from types import SimpleNamespace

    t0 = datetime(2026, 12, 20)

    def trial(start, stop, state="COMPLETE"):
        return SimpleNamespace(
            datetime_start=t0 + timedelta(seconds=start),
            datetime_complete=None if stop is None else t0 + timedelta(seconds=stop),
            state=SimpleNamespace(name=state),
        )

    # a round of two overlapping trials, one killed with its process and failed as stale when
    # the next session started 1,000 s later, then that session's round
    trials = [trial(0, 50), trial(10, 60, "PRUNED"), trial(20, 1060, "FAIL")]
    trials += [trial(1060, 1100), trial(1060, 1090), trial(1070, None, "RUNNING")]
    assert study.trials_busy_s(trials) == pytest.approx(60 + 40)
    assert study.trials_busy_s([]) == 0.0


def test_elapsed_counts_cells_run_side_by_side_once_and_no_gap_between_sessions():
    """Two cells in parallel (--jobs 2) for 100 s, then one resumed a day later for 30 s."""

    def cell(name, *phases):
        records = [{"phase": p, "seconds": s, "time": t, "device": "cpu"} for p, s, t in phases]
        return study_report.Cell(name, "td3", "env1", {}, {}, {}, records, {})

    a = cell("a", ("tune", 60, "2026-12-20T10:01:00Z"), ("train", 40, "2026-12-20T10:01:40Z"))
    b = cell("b", ("tune", 100, "2026-12-20T10:01:40Z"), ("eval", 30, "2026-12-21T10:00:30Z"))
    assert study_report.elapsed_s([a, b]) == pytest.approx(100 + 30)
    assert study_report.phase_table([a, b])[1] == pytest.approx(230)
    # a train phase resumed from its final checkpoint in the next session (0 s) after the
    # session's time limit stopped the cell before its eval: both runs are time spent
    c = cell("c", ("train", 50, "2026-12-20T09:00:50Z"), ("train", 0, "2026-12-21T11:00:00Z"))
    assert study_report.elapsed_s([a, b, c]) == pytest.approx(100 + 30 + 50)
    assert study_report.elapsed_s([]) == 0.0


def test_the_page_lists_each_untuned_field_that_is_not_sb2s_default():
    """SB2 2.10's TD3 batch is 128 and its buffer 50,000: a cell pinned otherwise is listed, a
    tuned field never is, and cells sharing a difference share its row."""

    def cell(name, pinned, tuned):
        config = {"settings": {"algo_config": pinned}, "tuned": tuned}
        return study_report.Cell(name, "td3", "env", {}, config, {}, [], {})

    sb2 = {"batch_size": 128, "buffer_size": 50_000, "hidden": [64, 64], "normalize_obs": False}
    cells = [
        cell("td3_env1", {**sb2, "batch_size": 100, "actor_lr": 0.0138}, {"actor_lr": 0.0138}),
        cell("td3_env2", {**sb2, "batch_size": 100, "tau": 0.05}, {"tau": 0.05}),
        cell("td3_env3", sb2, {}),
    ]
    assert study_report.sb2_differences(cells) == [
        ["batch_size", "100", "batch_size = 128", "td3_env1, td3_env2"]
    ]


def test_an_ablation_file_is_shown_beside_its_committed_cell(tmp_path):
    """``bench/study_ablation.py``'s statistics of per-seed rows, read back by the page."""
    from tests.bench_scripts import load

    ablation = load("study_ablation")
    assert parse_set(["actor_lr=3e-4", "her_strategy=future", "n=1e5"]) == {
        "actor_lr": 3e-4,  # a float without a dot is the number (YAML 1.2), not a string
        "her_strategy": "future",
        "n": 1e5,
    }

    def rows(ret, sr5):
        keys = ("final_distance", "success_50mm", "success_20mm")
        return {
            str(s): {"return": ret + s / 10, "success_5mm": sr5, **dict.fromkeys(keys, 0.5)}
            for s in range(3)
        }

    record = {
        "cell": "td3_env1",
        "overrides": {"actor_lr": 3e-4},
        "seeds": 3,
        "train_s": 12.0,
        "device": "cpu (1 core(s) of 2)",
        "primary_mode": "deterministic",
        "ablation": {"deterministic": {"stats": ablation.summarise(rows(-0.3, 0.4))}},
        "committed": {"deterministic": ablation.summarise(rows(-2.0, 0.0))},
    }
    (tmp_path / "ablation").mkdir()
    (tmp_path / "ablation" / "td3_env1_lr.json").write_text(json.dumps(record))
    text = "".join(study_report.ablation_section(tmp_path, "results"))
    row = next(line for line in text.splitlines() if line.startswith("| td3_env1"))
    assert "actor_lr=0.0003" in row and "-0.200 ± 0.100" in row and "-1.900 ± 0.100" in row
    assert "0.40 / 0.00" in row and "(results/ablation/td3_env1_lr.json)" in row
    assert study_report.ablation_section(tmp_path / "none", "results") == []


def test_an_ablation_that_makes_a_contradicted_finding_hold_explains_it(tmp_path):
    """Finding 1 contradicted by the cells (TD3 last) is *explained* by an ablation file whose
    TD3 per-seed rows put it beside TRPO; one that leaves TD3 last explains nothing."""
    returns = (-0.5, -0.4, -0.3, -0.6, -0.7, -2.0, -0.1, -1, -1)  # a2c … td3 (last), trpo …
    returns = dict(zip(study_report.ALGO_ORDER, returns, strict=True))
    cells = [_cell(a, ENV1, [r, r - 0.01, r + 0.01]) for a, r in returns.items()]
    cells = [dataclasses.replace(c, name=f"{c.algo}_env1") for c in cells]
    claim = "TD3 and TRPO give the best Env1 return"
    assert dict((c, v) for c, v, _ in study_report.findings(cells))[claim] == "contradicted"

    def ablation(name, ret):
        rows = {str(i): {"return": ret + i / 100, "success_5mm": 1.0} for i in range(3)}
        record = {"cell": "td3_env1", "overrides": {"actor_lr": 3e-4}, "primary_mode": "x"}
        record["ablation"] = {"deterministic": {"per_seed": rows, "stats": {}}}
        (tmp_path / "ablation").mkdir(exist_ok=True)
        (tmp_path / "ablation" / f"{name}.json").write_text(json.dumps(record))

    ablation("td3_env1_worse", -3.0)
    verdicts = {
        c: (v, e) for c, v, e in study_report.findings(cells, study_report.load_ablations(tmp_path))
    }
    assert verdicts[claim][0] == "contradicted"
    ablation("td3_env1_lr", -0.15)
    found = study_report.findings(cells, study_report.load_ablations(tmp_path))
    verdict, evidence = {c: (v, e) for c, v, e in found}[claim]
    assert verdict.startswith("explained") and "td3_env1_lr" in verdict
    assert "td3 -2.000" in evidence and "trpo -0.100, td3 -0.140" in evidence
    precise = "TD3 is the most precise agent on Env1 (SR@5 mm)"
    assert {c: v for c, v, _ in found}[precise].startswith("explained")  # SR@5 1.0 in the file
