"""The study's SB3 reference rows: the translation of each pinned cell, the raw files of a row
(a study cell's schema, read by the report), resuming and skipping, and the clear errors."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from study_checks import rerun_skips_and_page_rebuilds

from eval import study_report
from train import cli, sb3, study
from train import study_sb3 as s3
from train.common import EPISODE_KEYS
from train.config import ConfigError
from train.study import FULL_RESULTS, TINY, load_settings

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / FULL_RESULTS / "ppo_env2"
"""A study cell's committed raw files: the schema the SB3 rows must match."""


def _values(cell, tuned):
    pinned = load_settings(cell.study)["algo_config"]
    return {k: list(v) if isinstance(v, tuple) else v for k, v in {**pinned, **tuned}.items()}


def _tuned(cell) -> dict:
    path = ROOT / FULL_RESULTS / cell.study.name / "tune.json"
    return json.loads(path.read_text())["best_params"] if path.is_file() else {}


def test_rows_are_the_issue_s():
    assert {c.name: c.seeds for c in s3.CELLS} == {
        **{f"sb3_{a}_{e}": 10 for a in ("a2c", "ppo", "trpo") for e in ("env1", "env2")},
        "sb3_sac_her_env2": 3,
    }
    assert {c.name: c.primary for c in s3.CELLS if c.study.algo in ("ppo", "sac_her")} == {
        "sb3_ppo_env1": "stochastic",
        "sb3_ppo_env2": "stochastic",
        "sb3_sac_her_env2": "deterministic",
    }


@pytest.mark.parametrize("cell", s3.CELLS, ids=lambda c: c.name)
def test_every_pinned_and_tuned_field_has_an_sb3_form(cell):
    """Each field of the pinned cell and of its search space is translated, held or listed;
    each keyword named is one the SB3 config has; the translated run is the study cell's."""
    table = s3.TABLES[cell.study.algo]
    search = yaml.safe_load((ROOT / f"train/search/{cell.study.algo}.yaml").read_text())
    assert set(load_settings(cell.study)["algo_config"]) | set(search) <= set(table)
    fields = {f.name for f in dataclasses.fields(sb3.config_class(cell.algo))}
    named = {e.keyword for e in table.values() if isinstance(e, s3.Same | s3.Via)}
    assert named | set(s3.EXTRA[cell.study.algo]) <= fields
    tuned = _tuned(cell)
    run, cfg, tr = s3.resolve(cell, tuned=tuned)
    pinned = load_settings(cell.study)
    assert (run.obs, run.env_options) == (pinned["obs"], pinned["env_options"])
    assert (run.total_steps, run.seeds, cfg.norm_reward) == (200_000, cell.seeds, False)
    values = _values(cell, tuned)
    for name, entry in table.items():
        if isinstance(entry, s3.Same):
            got = getattr(cfg, entry.keyword)
            assert (list(got) if isinstance(got, tuple) else got) == values[name], name
    absent = [n for n, e in table.items() if isinstance(e, s3.Absent)]
    assert all(any(d.startswith(f"{n}=") for d in tr.deviations) for n in absent)
    assert {r["field"] for r in tr.table} - {None} == set(values)


def test_translation_facts_of_the_study_cells():
    """Numbers of the pinned cells in SB3's terms (SB2's sizes, the derived keywords)."""
    _, ppo, _ = s3.resolve(s3.cell_named("sb3_ppo_env2"), tuned={"clip_eps": 0.3})
    assert (ppo.num_envs, ppo.n_steps, ppo.batch_size, ppo.n_epochs) == (8, 128, 256, 4)
    assert ppo.clip_range == ppo.clip_range_vf == 0.3 and ppo.target_kl is None
    _, a2c, _ = s3.resolve(s3.cell_named("sb3_a2c_env1"), tuned={})
    assert (a2c.num_envs, a2c.n_steps, a2c.use_rms_prop, a2c.rms_prop_eps) == (8, 5, True, 1e-5)
    assert (a2c.normalize_advantage, a2c.gae_lambda, a2c.ent_coef) == (False, 1.0, 0.01)
    _, trpo, _ = s3.resolve(s3.cell_named("sb3_trpo_env2"), tuned={"max_kl": 0.05})
    assert (trpo.num_envs, trpo.n_steps, trpo.batch_size, trpo.n_critic_updates) == (1, 1024, 64, 3)
    assert (trpo.target_kl, trpo.cg_max_steps, trpo.cg_damping) == (0.05, 10, 0.01)
    assert (trpo.line_search_max_iter, trpo.line_search_shrinking_factor) == (10, 0.5)
    her_run, sac, _ = s3.resolve(s3.cell_named("sb3_sac_her_env2"), tuned={})
    assert (her_run.obs, sac.ent_coef, sac.learning_rate) == ("dict", "auto_1", 3e-4)
    with pytest.raises(ConfigError, match="one learning_rate"):  # critic_lr stays 3e-4
        s3.translate("sac_her", _values(s3.cell_named("sb3_sac_her_env2"), {"actor_lr": 1e-3}))
    _, sac, _ = s3.resolve(
        s3.cell_named("sb3_sac_her_env2"),
        tuned={"actor_lr": 1e-3, "critic_lr": 1e-3, "alpha_lr": 1e-3, "tau": 0.02},
    )
    assert (sac.learning_rate, sac.tau, sac.batch_size, sac.n_sampled_goal) == (1e-3, 0.02, 64, 4)
    assert (sac.train_freq, sac.gradient_steps, sac.learning_starts) == (1, 1, 100)
    assert (sac.hidden, sac.activation, sac.goal_selection_strategy) == ((64, 64), "relu", "future")


@pytest.mark.parametrize(
    ("field", "tuned_a", "tuned_b", "keyword"),
    [
        ("learning_rate", 1e-4, 2e-3, "learning_rate"),
        ("init_log_std", -1.0, 0.5, "log_std_init"),
        ("clip_eps", 0.1, 0.4, "clip_range_vf"),
        ("gae_lambda", 0.9, 0.99, "gae_lambda"),
    ],
)
def test_a_changed_tuned_value_changes_the_keyword(field, tuned_a, tuned_b, keyword):
    cell = s3.cell_named("sb3_ppo_env1")
    _, a, _ = s3.resolve(cell, tuned={field: tuned_a})
    _, b, _ = s3.resolve(cell, tuned={field: tuned_b})
    assert (getattr(a, keyword), getattr(b, keyword)) == (tuned_a, tuned_b)


def test_a_field_without_a_row_or_an_unheld_value_is_refused():
    cell = s3.cell_named("sb3_ppo_env2")
    values = _values(cell, {})
    with pytest.raises(ConfigError, match="no SB3 translation of ppo field.*new_knob"):
        s3.translate("ppo", {**values, "new_knob": 1})
    with pytest.raises(ConfigError, match="reward_scale=2.0 has no SB3 counterpart"):
        s3.translate("ppo", {**values, "reward_scale": 2.0})
    with pytest.raises(ConfigError, match="lr_schedule='linear'"):
        s3.translate("ppo", {**values, "lr_schedule": "linear"})


def test_missing_tune_json_names_the_file_and_the_command(tmp_path):
    cell = s3.cell_named("sb3_sac_her_env2")
    want = "sac_her_env2/tune.json does not exist.*mjx-reach study --algos sac_her --envs env2"
    with pytest.raises(ConfigError, match=want):
        s3.resolve(cell, results=tmp_path)
    with pytest.raises(ConfigError, match=want):
        s3.run_cell(tmp_path / "out", tmp_path / "work", cell, TINY, tiny=True, results=tmp_path)
    assert not (tmp_path / "out").exists() and not (tmp_path / "work").exists()


ONE_SEED = dataclasses.replace(TINY, seeds=1)


ARGV = ["study", "--families", "sb3", "--tiny", "--algos", "ppo", "--envs", "env2", "--seeds", "1"]


@pytest.fixture(scope="module")
def row(tmp_path_factory):
    """A tiny sb3_ppo_env2 row, one seed, through ``mjx-reach study --families sb3`` (trained
    in this process); the study cell's committed tune.json beside it, as at full scale.
    Run directories: ``root/work/sb3/<row>``."""
    root = tmp_path_factory.mktemp("sb3row")
    (root / "out" / "ppo_env2").mkdir(parents=True)
    shutil.copyfile(COMMITTED / "tune.json", root / "out" / "ppo_env2" / "tune.json")
    argv = [*ARGV, "--out", str(root / "out"), "--work", str(root / "work")]
    assert cli.main(argv) == 0
    return root, s3.cell_named("sb3_ppo_env2")


def _work(root: Path) -> Path:
    return root / "work" / "sb3"


def test_row_files_have_a_study_cell_s_schema(row):
    root, cell = row
    dest = root / "out" / "sb3" / cell.name
    ev, committed = (json.loads((d / "eval.json").read_text()) for d in (dest, COMMITTED))
    assert set(committed) <= set(ev)
    for mode in ("deterministic", "stochastic", "random"):
        assert set(ev[mode]) == {"0"}
        assert set(ev[mode]["0"]) == set(committed[mode]["0"])
    assert (ev["primary_mode"], ev["steps_asked"], ev["steps_per_seed"]) == ("stochastic", 800, 832)
    assert ev["episodes"] == TINY.episodes
    config = json.loads((dest / "config.json").read_text())
    assert set(json.loads((COMMITTED / "config.json").read_text())) <= set(config)
    assert config["settings_file"] == "train/study_cells/ppo_env2.yaml"
    assert config["tuned"] == _tuned(cell) and "ppo_env2/tune.json" in config["tuned_source"]
    assert config["sb3"]["keywords"]["clip_range_vf"] == config["tuned"]["clip_eps"]
    assert "832 (+4.00 %)" in config["sb3"]["steps"]
    assert config["command"].startswith("mjx-reach study --algos ppo --envs env2 --families sb3")
    assert config["commit"]
    header = (dest / "curves.csv").read_text().splitlines()[0].split(",")
    assert {"seed", "env_steps", "wall_time", *EPISODE_KEYS} <= set(header)
    phases = [json.loads(x) for x in (dest / "phases.jsonl").read_text().splitlines()]
    assert [p["phase"] for p in phases] == ["train", "eval"]
    assert phases[0]["device"].startswith("cpu, torch")
    src = _work(root) / cell.name / "seeds_0-0" / "seed_0" / "policy.npz"
    assert (dest / "best_policy.npz").read_bytes() == src.read_bytes()
    (loaded,) = study_report.load_cells(root / "out" / "sb3")
    assert (loaded.name, loaded.primary, loaded.env) == (cell.name, "stochastic", cell.env)
    assert np.isfinite(loaded.stats("stochastic", "return")["mean"])
    for table in (study_report.per_seed_table, study_report.other_mode_table):
        assert cell.name in table([loaded])
    assert cell.name in study_report.config_table([loaded], "results")
    assert cell.name in study_report.phase_table([loaded])[0]


def test_row_evaluation_is_the_study_family_s(row):
    """Deterministic rows are ``mjx-reach eval``'s MJX numbers for the files (the study's goals
    and −d²); the stochastic mode's Gaussian is SB3's own (mean and std)."""
    import torch

    from eval.evaluate import evaluate_run, load_run

    root, cell = row
    ev = json.loads((root / "out" / "sb3" / cell.name / "eval.json").read_text())
    group = _work(root) / cell.name / "seeds_0-0"
    ours = evaluate_run(load_run(group), "mjx", TINY.episodes)
    for key in ("return", "final_distance", "success_50mm"):
        assert ev["deterministic"]["0"][key] == pytest.approx(ours.per_seed[0][key], abs=1e-6)
        assert ev["random"]["0"][key] == pytest.approx(ours.random[0][key], abs=1e-6)
    assert ev["stochastic"]["0"]["return"] != ev["deterministic"]["0"]["return"]
    config = json.loads((root / "out" / "sb3" / cell.name / "config.json").read_text())
    mujoco = config["sb3"]["train_backend_deterministic"]["0"]  # the kinematic arm on MuJoCo C
    assert mujoco["return"] == pytest.approx(ev["deterministic"]["0"]["return"], abs=1e-4)
    policy = load_run(group).policies[0]
    params = s3.gaussian_params(policy, group / "seed_0" / "model.zip")
    model = sb3.sb3_class(cell.algo).load(group / "seed_0" / "model.zip", device="cpu")
    obs = np.random.default_rng(0).normal(size=(16, policy.obs_mean.size))
    norm = policy.meta["obs_norm"]
    normed = (obs - policy.obs_mean) / np.sqrt(policy.obs_var + norm["eps"])
    normed = np.clip(normed, -norm["clip"], norm["clip"])
    with torch.no_grad():
        dist = model.policy.get_distribution(torch.as_tensor(normed, dtype=torch.float32))
    mean, log_std = s3.gaussian_fn(policy.meta)(params, obs.astype(np.float32))
    np.testing.assert_allclose(mean, dist.distribution.mean.numpy(), atol=1e-4)
    np.testing.assert_allclose(np.exp(log_std), dist.distribution.stddev.numpy(), rtol=1e-5)


def test_a_done_row_is_skipped_and_an_interrupted_one_keeps_its_seeds(row, tmp_path):
    root, cell = row
    dest = root / "out" / "sb3" / cell.name
    stamp = (dest / "eval.json").stat().st_mtime_ns
    assert s3.run_cell(root / "out", _work(root), cell, ONE_SEED, tiny=True, command="t")
    assert (dest / "eval.json").stat().st_mtime_ns == stamp
    finished = _work(root) / cell.name / "seeds_0-0" / "summary.json"
    before = finished.read_bytes()
    stale = _work(root) / cell.name / "seeds_1-1"
    stale.mkdir()  # a group killed before its summary
    (stale / "config.yaml").write_text("cut off\n")
    two = dataclasses.replace(TINY, seeds=2)
    assert s3.run_cell(tmp_path / "out", _work(root), cell, two, tiny=True, command="t")
    assert finished.read_bytes() == before  # seed 0 kept, not trained again
    ev = json.loads((tmp_path / "out" / "sb3" / cell.name / "eval.json").read_text())
    assert ev["seeds"] == [0, 1] and (stale / "summary.json").is_file()
    curves = (tmp_path / "out" / "sb3" / cell.name / "curves.csv").read_text().splitlines()
    assert {r.split(",")[0] for r in curves[1:]} == {"0", "1"}


@pytest.mark.slow
def test_sac_her_row_end_to_end(tmp_path):
    """The HER row: dict observations, a whole episode of warm-up, the deterministic primary
    mode, SAC's state-dependent std read from the model."""
    cell = s3.cell_named("sb3_sac_her_env2")
    tuned = tmp_path / "results" / "sac_her_env2"
    tuned.mkdir(parents=True)
    best = {"actor_lr": 1e-3, "critic_lr": 1e-3, "alpha_lr": 1e-3, "gamma": 0.98, "tau": 0.01}
    (tuned / "tune.json").write_text(json.dumps({"best_trial": 7, "best_params": best}))
    out, work = tmp_path / "out", tmp_path / "work"
    assert s3.run_cell(out, work, cell, ONE_SEED, tiny=True, results=tmp_path / "results")
    ev = json.loads((out / "sb3" / cell.name / "eval.json").read_text())
    assert (ev["primary_mode"], ev["obs"], ev["steps_per_seed"]) == ("deterministic", "dict", 200)
    config = json.loads((out / "sb3" / cell.name / "config.json").read_text())
    assert config["sb3"]["keywords"]["learning_rate"] == 1e-3
    assert config["tuned_source"].endswith("(best trial 7)")
    assert ev["stochastic"]["0"]["return"] != ev["deterministic"]["0"]["return"]


def test_a_group_another_process_is_training_is_not_removed(tmp_path):
    """A group without a summary is removed before training again, unless its lock is held."""
    import fcntl

    from mjx_reach.rundir import LOCK, RunBusyError

    cell = s3.cell_named("sb3_ppo_env2")
    live = tmp_path / cell.name / "seeds_0-1"
    live.mkdir(parents=True)
    fd = os.open(live / LOCK, os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        run, cfg, _ = s3.resolve(cell, tiny=True, tuned={})
        with pytest.raises(RunBusyError, match="being written by"):
            s3.train_row(cell, run, cfg, tmp_path)
        assert live.is_dir()
    finally:
        os.close(fd)


def test_a_group_of_other_settings_is_not_mixed_in(row, tmp_path):
    """Seeds trained with other steps (another scale in the same work directory) are refused."""
    root, cell = row
    run, cfg, _ = s3.resolve(cell, tiny=True, tuned=_tuned(cell))
    longer = dataclasses.replace(run, seeds=1, total_steps=run.total_steps * 2)
    with pytest.raises(ConfigError, match="seeds_0-0 was trained with other settings"):
        s3.train_row(cell, longer, cfg, _work(root))


def test_the_family_picks_rows_by_their_study_cell():
    sb3_family = study.families(["sb3"])[0]
    assert sb3_family is s3.SB3 and not sb3_family.tunes
    assert [c.name for c in sb3_family.cells(["ppo"])] == ["sb3_ppo_env1", "sb3_ppo_env2"]
    assert [c.name for c in sb3_family.cells(None, ["env2"])][-1] == "sb3_sac_her_env2"
    assert sb3_family.cells(["acktr"]) == [] and len(sb3_family.cells()) == len(s3.CELLS)
    with pytest.raises(ConfigError, match="unknown study algorithm 'ppo2'"):
        sb3_family.cells(["ppo2"])
    rows = {(c.env, c.study.algo) for c in s3.CELLS}
    assert rows == {(e, a) for e, algos in study_report.SB3_ROWS.items() for a in algos}


def test_a_rerun_skips_the_row_and_the_page_shows_it(row, tmp_path):
    root, cell = row
    argv = [*ARGV, "--out", str(root / "out"), "--work", str(root / "work")]
    dest = root / "out" / "sb3" / cell.name
    text = rerun_skips_and_page_rebuilds(argv, root / "out", dest, tmp_path)
    table1, table2 = text.split("## Table 2")[0], text.split("## Table 2")[1].split("\n## ")[0]
    assert "| SB3 reference (ours) PPO | – | 0 | *not run yet* |" in table1
    assert "SB3 reference (ours) SAC+HER" not in table1  # Env2 only
    assert "| **SB3 reference (ours) PPO** | stoch. | 1 |" in table2
    assert "| SB3 reference (ours) SAC+HER | – | 0 | *not run yet* |" in table2
    ev = json.loads((dest / "eval.json").read_text())
    assert f"(CPU, seeds' sum {ev['train_wall_s']:.1f}) |" in table2
    section = text.split("## SB3 reference (ours): ")[1]
    assert section.startswith("Stable-Baselines3 on the study cells — 1 of 7 rows")
    assert "- Not run yet: sb3_a2c_env1, sb3_ppo_env1, sb3_trpo_env1, sb3_a2c_env2, " in section
    assert "- Seeds per row: sb3_ppo_env2 1\n" in section
    assert "- **sb3_ppo_env2** (`stable_baselines3.PPO`" in section and "n_steps=8" in section
    config = json.loads((dest / "config.json").read_text())
    assert all(d in section for d in config["sb3"]["deviations"])
    assert "| sb3_ppo_env2 | 0 | stoch. |" in section  # per seed


def test_a_row_it_cannot_run_is_reported_and_the_study_goes_on(tmp_path, capsys):
    argv = ["study", "--tiny", "--families", "sb3", "--algos", "sac_her", "--out"]
    argv += [str(tmp_path / "out"), "--work", str(tmp_path / "work")]
    assert cli.main(argv) == cli.EXIT_UNFINISHED
    err = capsys.readouterr().err
    assert "sb3/sb3_sac_her_env2 failed: ConfigError" in err and "sac_her_env2/tune.json" in err
    assert not (tmp_path / "out" / "sb3").exists()


def test_an_unknown_family_is_refused_with_the_three_named(tmp_path, capsys):
    argv = ["study", "--families", "sb3", "sb4", "--out", str(tmp_path / "out")]
    assert cli.main([*argv, "--work", str(tmp_path / "work")]) == cli.EXIT_BAD_INPUT
    assert "unknown study family 'sb4'; the families: study, mjx, sb3" in capsys.readouterr().err
    assert not (tmp_path / "out").exists() and not (tmp_path / "work").exists()


def test_a_row_trained_on_an_earlier_tuning_of_its_cell_is_named():
    """A study cell tuned again after its SB3 row ran leaves the row on the old values: the
    page names the row with both sets; a row on the cell's values is not named."""

    def cell(name, config=None, tune=None):
        return study_report.Cell(name, "sac_her", "env2", {}, config or {}, tune or {}, [], {})

    study_cells = [cell("sac_her_env2", tune={"best_params": {"gamma": 0.98}})]
    study_cells.append(cell("ppo_env1", tune={"best_params": {"gamma": 0.9}}))
    rows = [cell("sb3_sac_her_env2", {"tuned": {"gamma": 0.95}})]
    rows.append(cell("sb3_ppo_env1", {"tuned": {"gamma": 0.9}}))
    stale = study_report.stale_tunings(rows, study_cells)
    assert stale == [
        "sb3_sac_her_env2 (trained on {'gamma': 0.95}; sac_her_env2 now holds {'gamma': 0.98})"
    ]
