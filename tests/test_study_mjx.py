"""``mjx-reach study``'s ``mjx`` family (train/study.py, eval/study_report.py): the 18 cells
resolved as ``mjx-reach train`` resolves them (bundled settings, CPU profile), untuned; a tiny
cell end to end, its raw files, resuming, its rows on the page rebuilt byte for byte."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import yaml
from study_checks import rerun_skips_and_page_rebuilds

from train import cli, config, platform, study

ENV1, ENV2 = "WidowxReach-Fixed-v0", "WidowxReach-Random-v0"
RUN = {"seeds": 10, "seed": 0, "run": "cell", "runs_dir": "runs"}


def _resolved(family, cell):
    run, cfg = family.resolve(cell, {}, dict(RUN))
    return run.to_dict(), cfg.to_dict()


def test_every_mjx_cell_takes_the_bundled_settings_and_the_cpu_profile():
    """On the CPU: the bundled observation, reward and step budget of each file, the CPU
    profile's sizes for the off-policy agents; the study's run values on top."""
    cells = study.MJX.cells()
    assert [c.name for c in cells] == [c.name for c in study.STUDY.cells()] and len(cells) == 18
    for cell in cells:
        run, cfg = study.MJX.resolve(cell, {}, {**RUN, "eval_episodes": 1000})
        bundled = config.load_yaml(config.bundled_hparams(cell.algo))
        section = config.sections(bundled, cell.env, run.obs)
        profile = platform.cpu_settings(cell.algo, cell.env)
        assert run.platform == "cpu" and run.obs == config.bundled_obs(cell.algo, cell.env)
        assert run.total_steps == profile.get("total_steps", section["total_steps"]), cell.name
        assert run.env_options.get("reward") == section.get("reward"), cell.name
        assert cfg.num_envs == profile.get("num_envs", section["num_envs"]), cell.name
        assert (run.seeds, run.eval_episodes) == (10, 1000)
    ppo, _ = study.MJX.resolve(study.Cell("ppo", "env2"), {}, dict(RUN))
    assert ppo.obs == "goal_base" and ppo.total_steps == 5_000_000


def test_a_bundled_settings_edit_changes_the_mjx_cell_and_no_study_cell(tmp_path, monkeypatch):
    cell = study.Cell("ppo", "env1")
    off = study.Cell("td3", "env2")
    before = {f.name: _resolved(f, cell) for f in (study.STUDY, study.MJX)}
    before_td3 = _resolved(study.MJX, off)
    profile_steps = platform.cpu_settings("td3", ENV2)["total_steps"]
    edited = tmp_path / "hparams"
    shutil.copytree(config.HPARAMS_DIR, edited)
    ppo = yaml.safe_load((edited / "ppo.yaml").read_text())
    ppo["default"]["hidden"] = [32, 32]
    (edited / "ppo.yaml").write_text(yaml.safe_dump(ppo))
    monkeypatch.setattr(config, "HPARAMS_DIR", edited)
    profile = {**platform.CPU_PROFILE, "td3": {**platform.CPU_PROFILE["td3"], ENV2: {}}}
    monkeypatch.setattr(platform, "CPU_PROFILE", profile)
    assert _resolved(study.STUDY, cell) == before["study"]
    run, algo = _resolved(study.MJX, cell)
    assert algo["hidden"] == (32, 32) and before["mjx"][1]["hidden"] == (64, 64)
    assert {**algo, "hidden": (64, 64)} == before["mjx"][1] and run == before["mjx"][0]
    run, _ = _resolved(study.MJX, off)
    assert before_td3[0]["total_steps"] == profile_steps and run["total_steps"] == 5_000_000


def test_the_notes_are_the_header_and_the_envs_own_comments(tmp_path):
    path = tmp_path / "x.yaml"
    path.write_text(
        "# X per env.\n# Measured on A.\ndefault:\n  lr: 1\n\n# Env1: measured on B.\n"
        f"{ENV1}:\n  obs: paper\n\n# Env2: measured on C,\n# two lines.\n{ENV2}:\n  obs: goal\n"
    )
    assert study.hparams_notes(path, ENV2, "goal") == [
        "X per env. Measured on A.",
        "Env2: measured on C, two lines.",
    ]
    assert study.hparams_notes(path, ENV1, "paper")[1] == "Env1: measured on B."
    cell = study.Cell("ppo", "env2")
    run, _ = study.MJX.resolve(cell, {}, dict(RUN))
    record = study.MJX.settings(cell, run)
    assert record["settings_file"] == "train/hparams/ppo.yaml" and record["cpu_profile"] == {}
    assert record["settings_notes"][1].startswith("Env2 (goal obs): -d without value clipping")


def test_sizes_flags_apply_to_every_family_and_trials_only_to_the_tuned_one():
    def full(**kw):
        return [is_full for _, _, is_full in study.StudyRequest(**kw).scales()]

    assert [f.name for f, _, _ in study.StudyRequest().scales()] == list(study.FAMILIES)
    assert full(family_names=["mjx"]) == [True]
    assert full(family_names=["mjx"], trials=3) == [True]  # the mjx family is not tuned
    assert full(family_names=["mjx", "study"], trials=3) == [False, True]
    assert full(family_names=["mjx"], steps=200_000) == [False]
    ((_, scale, _),) = study.StudyRequest(family_names=["mjx"]).scales()
    assert (scale.seeds, scale.steps, scale.episodes) == (10, None, 1000)
    ((_, scale, _),) = study.StudyRequest(family_names=["mjx"], tiny=True).scales()
    assert scale == study.TINY


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """One tiny mjx cell (PPO, Env2: 2 seeds, one chunk), run once."""
    tmp = tmp_path_factory.mktemp("mjx")
    argv = ["study", "--tiny", "--families", "mjx", "--algos", "ppo", "--envs", "env2"]
    argv += ["--work", str(tmp / "runs"), "--out", str(tmp / "results")]
    assert cli.main(argv) == 0
    return tmp, argv


def test_tiny_mjx_cell_raw_files(tiny):
    tmp, _ = tiny
    cell = tmp / "results" / "mjx" / "ppo_env2"
    names = {"config.json", "eval.json", "curves.csv", "best_policy.npz", "phases.jsonl"}
    assert {p.name for p in cell.iterdir()} == names  # untuned: no tune.json, no trials.csv
    assert not (tmp / "results" / "ppo_env2").exists()  # the study's cell is another family's
    ev = json.loads((cell / "eval.json").read_text())
    assert ev["primary_mode"] == "deterministic" and ev["episodes"] == study.TINY.episodes
    assert set(ev["deterministic"]) == set(ev["stochastic"]) == set(ev["random"]) == {"0", "1"}
    assert ev["obs"] == "goal_base" and "reach_time_study_5mm" in ev["deterministic"]["0"]
    cfg = json.loads((cell / "config.json").read_text())
    assert cfg["family"] == "mjx" and cfg["settings_file"] == "train/hparams/ppo.yaml"
    assert cfg["tuned"] == {} and cfg["platform"] == "cpu"
    assert cfg["resolved"]["run"]["env_options"]["reward"] == "distance_bonus"
    assert cfg["resolved"]["algo"]["hidden"] == [16, 16]  # --tiny's sizes, recorded
    assert cfg["command"].startswith("mjx-reach study --algos ppo --envs env2 --families mjx")
    assert {"cpu", "cores", "device"} <= set(cfg["machine"]) and cfg["commit"]
    phases = [json.loads(x)["phase"] for x in (cell / "phases.jsonl").read_text().splitlines()]
    assert phases == ["train", "eval"]
    assert (tmp / "runs" / "mjx" / "ppo_env2" / "summary.json").is_file()


def test_mjx_rerun_skips_the_cell_and_the_page_rebuilds_byte_for_byte(tiny, tmp_path):
    tmp, argv = tiny
    results = tmp / "results"
    text = rerun_skips_and_page_rebuilds(argv, results, results / "mjx" / "ppo_env2", tmp_path)
    table1, table2 = text.split("## Table 2")[0], text.split("## Table 2")[1].split("##")[0]
    assert "| mjx-reach, our settings PPO | – | 0 | *not run yet* |" in table1
    assert "| **mjx-reach, our settings PPO** | deter. | 2 |" in table2
    assert "| mjx-reach, study protocol PPO | – | 0 | *not run yet* |" in table2
    assert "| **mjx-reach, our settings random** | uniform, 5 ep. | 2 |" in table2
    assert "## mjx-reach, our settings: the bundled settings, untuned — 1 of 18 cells" in text
    assert "- **ppo_env2**: `train/hparams/ppo.yaml` (observation `goal_base`)" in text
    assert "*Measured against (the file's comments):* PPO hyperparameters" in text
    assert "# The study's protocol on mjx-reach: 0 of 18 cells" in text


def test_a_run_left_by_other_settings_is_refused_not_committed(tiny, tmp_path, monkeypatch, capsys):
    """A finished run in the work directory from before a bundled edit: evaluating it would
    commit its numbers under today's settings, so the cell fails naming the field."""
    tmp, argv = tiny
    shutil.copytree(tmp / "runs", tmp_path / "runs")
    edited = tmp_path / "hparams"
    shutil.copytree(config.HPARAMS_DIR, edited)
    ppo = yaml.safe_load((edited / "ppo.yaml").read_text())
    bundled, ppo[ENV2]["gamma"] = ppo[ENV2]["gamma"], 0.9
    (edited / "ppo.yaml").write_text(yaml.safe_dump(ppo))
    monkeypatch.setattr(config, "HPARAMS_DIR", edited)
    out = tmp_path / "results"
    assert cli.main([*argv, "--work", str(tmp_path / "runs"), "--out", str(out)]) != 0
    err = capsys.readouterr().err
    assert "mjx/ppo_env2 failed: ConfigError" in err, err
    assert f"gamma: {bundled} there, 0.9 now" in err, err
    assert not (out / "mjx" / "ppo_env2" / "eval.json").exists()
    assert (tmp_path / "runs" / "mjx" / "ppo_env2" / "summary.json").is_file()  # kept
    monkeypatch.undo()  # today's settings again; more evaluation episodes do not retrain it
    args = [*argv, "--work", str(tmp_path / "runs"), "--out", str(out), "--episodes", "3"]
    assert cli.main(args) == 0
    ev = json.loads((out / "mjx" / "ppo_env2" / "eval.json").read_text())
    assert (
        ev["episodes"] == 3
        and ev["train_wall_s"]
        == json.loads((tmp / "results" / "mjx" / "ppo_env2" / "eval.json").read_text())[
            "train_wall_s"
        ]
    )


def test_a_cell_evaluated_in_one_mode_shows_no_other_mode(tiny, tmp_path):
    """The off-policy mjx cells are evaluated deterministically only."""
    tmp, _ = tiny
    results = tmp_path / "results"
    shutil.copytree(tmp / "results", results)
    cell = results / "mjx" / "td3_env2"
    (results / "mjx" / "ppo_env2").rename(cell)
    ev = json.loads((cell / "eval.json").read_text())
    del ev["stochastic"]
    (cell / "eval.json").write_text(json.dumps({**ev, "algo": "td3", "cell": "td3_env2"}))
    text = study.write_pages(results, tmp_path / "page.md")[0].read_text()
    section = text.split("## mjx-reach, our settings")[1]
    assert "| td3_env2 | 0 | deter. |" in section
    assert section.split("### The on-policy agents, stochastic")[1].split("###")[0].strip() == (
        "*No cell finished yet.*"
    )


def test_an_unknown_family_is_refused_before_anything_runs(tmp_path, capsys):
    argv = ["study", "--families", "mjx", "sb4", "--work", str(tmp_path / "runs")]
    code = cli.main([*argv, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == cli.EXIT_BAD_INPUT and "unknown study family 'sb4'" in err, err
    assert "study, mjx" in err
    assert not (tmp_path / "out").exists() and not (tmp_path / "runs").exists()


def test_which_modes_each_family_evaluates_primary_first():
    """The study's rule (on-policy stochastic, both modes everywhere); the mjx family's
    deterministic policy, the on-policy agents also stochastic."""
    td3, ppo = study.Cell("td3", "env1"), study.Cell("ppo", "env1")
    assert study.MJX.modes(td3) == ("deterministic",)
    assert study.MJX.modes(ppo) == ("deterministic", "stochastic")
    assert study.STUDY.modes(td3) == ("deterministic", "stochastic")
    assert study.STUDY.modes(ppo) == ("stochastic", "deterministic")
    assert study.STUDY.tunes and not study.MJX.tunes


def test_every_committed_mjx_cell_is_todays_bundled_settings():
    """A bundled-settings edit leaves no committed row (README table, study page) showing numbers
    of settings no longer bundled: rerun that cell (``mjx-reach study --families mjx --algos A
    --envs E --commit``) or remove it, and its row goes until it is back."""
    from train.config import plain
    from train.runner import resolve_run

    committed = sorted(Path("docs/results/mjx").glob("*/config.json"))
    for path in committed:
        recorded = json.loads(path.read_text())["resolved"]
        run = recorded["run"]
        now, cfg = resolve_run(algo=run["algo"], env=run["env"], platform=run["platform"])
        stale = f"{path.parent}: its settings are no longer the bundled ones; rerun or remove it"
        bare, budgeted = plain(cfg.to_dict()), plain(cfg.with_budget(run["total_steps"]).to_dict())
        derived = {k for k in bare if bare[k] != budgeted[k]}  # filled from the step budget
        # a field added after the record ran at its default: the behaviour from before it
        defaults = plain(type(cfg)().to_dict())
        algo = {**{k: defaults[k] for k in defaults.keys() - recorded["algo"]}, **recorded["algo"]}
        assert {k: v for k, v in algo.items() if k not in derived} == {
            k: v for k, v in budgeted.items() if k not in derived
        }, stale
        for key in derived:  # recorded at the budget, or unfilled (a record from before)
            assert algo[key] in (bare[key], budgeted[key]), f"{stale} ({key})"
        for key in ("obs", "env_options", "total_steps"):
            assert plain(now.to_dict())[key] == run[key], f"{stale} ({key})"
