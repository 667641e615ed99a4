"""Evaluation: the study's metrics on hand-made traces, the jnp policy forward pass, MJX/PyBullet
evaluation of tiny trained runs, the report files, the study benchmark and bad-input errors."""

from __future__ import annotations

import csv
import json
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numerics import assert_forward_parity, forward_error_bound
from policies import write_policy

from eval.evaluate import EvalError, evaluate_run, load_run, policy_run
from eval.report import (
    make_report,
    plot_curves,
    read_curves,
    rolling_mean,
    smoothing_window,
    write_eval,
)
from eval.study import STUDY, study_name
from hardware.metrics import episode_metrics
from hardware.policy import ACTIVATIONS, SQUASHES, PolicyFileError, load_policy, save_policy
from mjx_reach.episodes import jax_policy
from train import cli

ENV1, ENV2 = "WidowxReach-Fixed-v0", "WidowxReach-Random-v0"


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """The tiny study (``mjx-reach study --tiny``: PPO, Env1 and Env2, paper layout, 2 seeds, one
    chunk), run once: its run directories serve every test below."""
    tmp = tmp_path_factory.mktemp("study")
    argv = ["study", "--tiny", "--algos", "ppo", "--work", str(tmp / "runs")]
    assert cli.main([*argv, "--out", str(tmp / "docs" / "results")]) == 0
    return tmp / "runs", tmp / "docs" / "results.md"


def _gym_ready() -> bool:
    try:
        import gymnasium
        import pybullet  # noqa: F401
    except ImportError:
        return False
    return f"mjx_reach/{ENV1}" in gymnasium.registry


# --- metrics -----------------------------------------------------------------------------------


def test_metrics_on_hand_made_traces():
    """Three 5-step episodes; every expected value worked out by hand below."""
    distances = [
        [0.060, 0.040, 0.030, 0.015, 0.012],  # ends at 12 mm: within 50 mm from step 2, 20 from 4
        [0.050, 0.030, 0.008, 0.0004, 0.900],  # early stop after step 4 (0.4 mm); 0.9 is padding
        [0.010, 0.020, 0.060, 0.070, 0.080],  # was within 10 mm at step 1 but ends at 80 mm
    ]
    m = episode_metrics(distances, lengths=[5, 4, 5], returns=[-1.0, -2.0, -3.0])
    assert m["episodes"] == 3 and m["return"] == pytest.approx(-2.0)
    assert m["final_distance"] == pytest.approx((0.012 + 0.0004 + 0.080) / 3)
    # success is judged on the final step only (episode 2 fails everywhere)
    assert m["success_50mm"] == pytest.approx(2 / 3)  # 0.05 <= 0.05 counts
    assert m["success_20mm"] == pytest.approx(2 / 3)
    for key in ("10mm", "5mm", "2mm", "1mm", "0.5mm"):
        assert m[f"success_{key}"] == pytest.approx(1 / 3)  # episode 1 only
    # reach time: first step within X, averaged over ALL successful episodes
    assert m["reach_time_50mm"] == pytest.approx((2 + 1) / 2)  # the last-episode bug gives 1
    assert m["reach_time_20mm"] == pytest.approx((4 + 3) / 2)  # the last-episode bug gives 3
    assert m["reach_time_10mm"] == 3
    assert m["reach_time_5mm"] == m["reach_time_0.5mm"] == 4


def test_metrics_without_success_and_shapes():
    m = episode_metrics([[0.3, 0.2], [0.2, 0.1]])
    assert m["success_50mm"] == 0 and np.isnan(m["reach_time_50mm"]) and "return" not in m
    with pytest.raises(ValueError, match="lengths"):
        episode_metrics([[0.1, 0.1]], lengths=[3])


def test_rolling_mean_skips_nan():
    x = np.array([1.0, np.nan, 3.0, 5.0])
    assert np.allclose(rolling_mean(x, window=2), [1.0, 1.0, 3.0, 4.0])
    assert np.allclose(rolling_mean(np.arange(4.0), window=50), [0.0, 0.5, 1.0, 1.5])


def _write_curve(path, returns, success):
    path.parent.mkdir(parents=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["env_steps", "return", "success_20mm"])
        for i, (r, s) in enumerate(zip(returns, success, strict=True)):
            w.writerow([(i + 1) * 100, "" if np.isnan(r) else r, s])


def test_plotted_curve_is_the_logged_curve_smoothed(tmp_path):
    """The numbers behind a curve image (its .csv) are, row by row, the seed mean of a centred
    mean over the stated window of each seed's curve.csv, computed here by hand; the last
    point is the last row both seeds logged, the first the first row."""
    rng = np.random.default_rng(0)
    returns = [np.linspace(-5, -1, 130) + rng.normal(0, 0.3, 130) for _ in range(2)]
    returns[0][[0, 7, 8, 60]] = np.nan  # chunks with no finished episode
    success = [np.clip(np.linspace(0, 1.2, 130), 0, 1) for _ in range(2)]
    for seed in (0, 1):
        n = 130 if seed == 0 else 121  # a partial seed: only the shared rows are drawn
        curve = tmp_path / "run" / f"seed_{seed}" / "curve.csv"
        _write_curve(curve, returns[seed][:n], success[seed][:n])
    image = plot_curves([("ppo", read_curves(tmp_path / "run"))], "Env1", tmp_path / "c.png")
    with open(image.with_suffix(".csv"), newline="") as f:
        drawn = list(csv.DictReader(f))
    logged = [read_curves(tmp_path / "run")[s] for s in (0, 1)]
    for metric in ("return", "success_20mm"):
        line = [r for r in drawn if r["metric"] == metric]
        assert len(line) == 121 and {r["window"] for r in line} == {"11"}  # 121 // 10 -> odd
        for i, row in enumerate(line):
            half = min(5, i, 120 - i)
            windows = [c[metric][i - half : i + half + 1] for c in logged]
            per_seed = [w[np.isfinite(w)].mean() for w in windows if np.isfinite(w).any()]
            assert float(row["env_steps"]) == logged[0]["env_steps"][i]
            assert float(row["mean"]) == pytest.approx(np.mean(per_seed), abs=1e-12), (metric, i)
            assert float(row["std"]) == pytest.approx(np.std(per_seed), abs=1e-12)
        last = np.mean([c[metric][120] for c in logged])
        assert float(line[-1]["mean"]) == pytest.approx(last, abs=1e-12)
    assert float(drawn[0]["mean"]) == pytest.approx(returns[1][0])  # seed 0's first row is NaN
    assert [smoothing_window(n) for n in (1, 29, 30, 49, 500, 5000)] == [1, 1, 3, 3, 49, 51]


def test_study_numbers():
    assert STUDY[ENV1]["TD3"]["success_10mm"] == 1.0 and STUDY[ENV2]["SAC+HER"]["return"] == -0.27
    assert STUDY[ENV1]["random"]["train_wall_s"] is None and len(STUDY[ENV2]) == 10
    assert [study_name(a) for a in ("td3_her", "sb3_sac_her", "a2c", "new")] == [
        "TD3+HER",
        "SAC+HER",
        "A2C",
        "new",
    ]


# --- the jnp forward pass ----------------------------------------------------------------------


@pytest.mark.parametrize("layout", ["paper", "goal", "dict", "dict_base"])
def test_jax_forward_matches_numpy_policy(tmp_path, layout):
    """Every activation and squash, with and without normalization, eager and jitted, at batch
    sizes that take different matmul kernels, within the float32 error bound of the forward
    pass (tests/numerics.py): each name's ``jax.nn`` function in the one table computes its
    NumPy meaning; test_numerics.py re-runs it under other XLA reduction orders."""
    rng = np.random.default_rng(0)
    size = 9 if layout == "paper" else 15
    obs = (
        {
            "observation": rng.normal(size=(1000, 9)),
            "achieved_goal": rng.normal(size=(1000, 3)) * 0.3,  # metres, as the arm's
            "desired_goal": rng.normal(size=(1000, 3)) * 0.3,
        }
        if layout.startswith("dict")
        else rng.normal(size=(1000, size))
    )
    for i, (activation, squash) in enumerate((a, s) for a in ACTIVATIONS for s in SQUASHES):
        layers = [
            (rng.normal(size=(size, 32)), rng.normal(size=32)),
            (rng.normal(size=(32, 16)) * 0.5, rng.normal(size=16)),
            (rng.normal(size=(16, 6)) * 0.5, rng.normal(size=6)),
        ]
        path = write_policy(
            tmp_path / f"p{i}.npz",
            layers,
            goal="random",
            obs=layout,
            activation=activation,
            squash=squash,
            normalize=i % 2 == 0,
            obs_mean=rng.normal(size=size),
            obs_var=rng.uniform(0.1, 2.0, size),
        )
        policy = load_policy(path)
        params, act = jax_policy(policy)
        jitted = jax.jit(act)
        for batch in (1, 1000):
            rows = jax.tree.map(lambda v, n=batch: v[:n], obs)
            bound = forward_error_bound(policy, rows)
            for how, forward in (("eager", act), ("jit", jitted)):
                assert_forward_parity(
                    forward(params, jax.tree.map(lambda v: jnp.asarray(v, jnp.float32), rows)),
                    policy.act(rows),
                    bound,
                    err_msg=f"{activation}/{squash}, batch {batch} ({how})",
                )


# --- evaluation of trained runs ----------------------------------------------------------------


@pytest.mark.parametrize("name", ["ppo_env1", "ppo_env2"])
def test_make_eval_repeats_the_training_summary(study, name):
    """``mjx-reach eval`` (what ``make eval`` runs) on a run's policy files gives the numbers its
    training summary printed: the same episodes (``EVAL_SEED``'s goals, random ones on Env2),
    the same reward, a forward pass equal to the trainer's."""
    runs, _ = study
    summary = json.loads((runs / name / "summary.json").read_text())
    episodes = int(summary["eval"]["0"]["episodes"])
    argv = ["eval", "--run", name, "--runs-dir", str(runs), "--episodes", str(episodes)]
    assert cli.main(argv) == 0
    with open(runs / name / "eval" / "mjx.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["policy"] == "ppo"]
    assert [r["seed"] for r in rows] == ["0", "1"]
    for row in rows:
        trainer = summary["eval"][row["seed"]]
        for key in ("return", "final_distance", "success_50mm", "success_20mm"):
            assert float(row[key]) == pytest.approx(trainer[key], abs=1e-5), (row["seed"], key)
    if name == "ppo_env2":  # random goals: the two seeds' episodes are told apart
        assert summary["eval"]["0"]["final_distance"] != summary["eval"]["1"]["final_distance"]


def test_random_reference_policy(study):
    """The random policy is one uniform action stream per seed, near the study's Env1 return."""
    runs, _ = study
    run = load_run(runs / "ppo_env1")
    assert run.seeds == [0, 1] and run.missing == [] and run.label == "ppo"
    result = evaluate_run(run, "mjx", episodes=10)
    assert set(result.random) == {0, 1}
    for m in result.random.values():
        assert -4.0 < m["return"] < -2.0  # the study's random Env1 return is -2.98
    assert result.random[0]["return"] != result.random[1]["return"]  # one stream per seed


def test_cli_eval_writes_csv_and_markdown(study, capsys):
    runs, _ = study
    argv = ["eval", "--run", "ppo_env2", "--runs-dir", str(runs), "--episodes", "10"]
    assert cli.main(argv) == 0
    eval_dir = runs / "ppo_env2" / "eval"
    with open(eval_dir / "mjx.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["policy"], r["seed"]) for r in rows] == [
        ("ppo", "0"),
        ("ppo", "1"),
        ("random", "0"),
        ("random", "1"),
    ]
    assert {"return", "success_5mm", "reach_time_0.5mm"} <= set(rows[0])
    md = (eval_dir / "mjx.md").read_text()
    assert "Env2 (random goal)" in md and "| ppo | 2 |" in md and "| random |" in md
    assert "mjx.md" in capsys.readouterr().out


def test_report_from_two_runs(study, tmp_path):
    runs, _ = study
    out = tmp_path / "report"
    paths = make_report([runs / "ppo_env1", runs / "ppo_env2"], out, episodes=10, transfer=False)
    names = {p.name for p in paths}
    assert {
        "results.md",
        "results.csv",
        "results.tex",
        "curves_env1.png",
        "curves_env2.png",
        "curves_ppo.png",
    } <= names
    for p in paths:
        if p.suffix == ".png":
            assert p.read_bytes()[:4] == b"\x89PNG"
    md = (out / "results.md").read_text()
    assert "Table 1 — Env1 (fixed goal)" in md and "Table 2 — Env2 (random goal)" in md
    assert "-0.140" in md and "TD3+HER (study only)" in md  # the study's numbers beside ours
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["env"], r["algorithm"]) for r in rows] == [
        (ENV1, "ppo"),
        (ENV1, "random"),
        (ENV2, "ppo"),
        (ENV2, "random"),
    ]
    assert rows[0]["seeds"] == "0 1"
    walls = [  # the table's training time is the one each policy file records
        load_policy(runs / "ppo_env1" / f"seed_{s}" / "policy.npz").meta["metrics"]["train_wall_s"]
        for s in (0, 1)
    ]
    assert float(rows[0]["train_wall_s_mean"]) == pytest.approx(np.mean(walls))
    assert float(rows[0]["train_wall_s_std"]) == pytest.approx(np.std(walls), abs=1e-9)
    tex = (out / "results.tex").read_text()
    assert tex.count(r"\begin{tabular}") == 2 and r"SR@50mm" in tex and r"$\pm$" in tex


def test_study_command_writes_its_page(study):
    """Its run directories and report (the study's own tests: tests/test_study.py)."""
    runs, out = study
    assert {"ppo_env1", "ppo_env2"} <= {p.name for p in runs.iterdir()}
    md = out.read_text()
    assert "| **mjx-reach, study protocol PPO** | stoch. | 2 |" in md
    assert "| study (paper) PPO | study's | 10 | -0.140 |" in md
    assert (out.parent / "results" / "ppo_env2" / "eval.json").is_file()


@pytest.mark.skipif(not _gym_ready(), reason="needs gymnasium, pybullet and mjx_reach.gym_env")
def test_pybullet_matches_mjx_in_kinematic_mode(study, tmp_path):
    """The same policies on the same goals: < 1 mm apart in mean final distance; the report's
    transfer table holds the differences."""
    runs, _ = study
    run = load_run(runs / "ppo_env2")
    assert run.env["dynamics"] == "kinematic"
    mjx = evaluate_run(run, "mjx", episodes=10, random=False)
    bullet = evaluate_run(run, "pybullet", episodes=10, random=False)
    for seed in run.seeds:
        a, b = mjx.per_seed[seed], bullet.per_seed[seed]
        assert abs(a["final_distance"] - b["final_distance"]) < 1e-3
        assert a["return"] == pytest.approx(b["return"], abs=1e-3)
    paths = make_report([runs / "ppo_env1"], tmp_path, episodes=10)
    with open(tmp_path / "transfer.csv", newline="") as f:
        (row,) = list(csv.DictReader(f))
    assert abs(float(row["final_distance_diff"])) < 1e-3 and tmp_path / "transfer.csv" in paths
    assert "MJX → PyBullet" in (tmp_path / "results.md").read_text()


@pytest.mark.skipif(not _gym_ready(), reason="needs gymnasium and mjx_reach.gym_env")
def test_mujoco_backend_and_single_policy_file(study, tmp_path):
    runs, _ = study
    run = policy_run(runs / "ppo_env1" / "seed_0" / "policy.npz")
    result = evaluate_run(run, "mujoco", episodes=10, random=False)
    mjx = evaluate_run(run, "mjx", episodes=10, random=False)
    assert result.per_seed[0]["final_distance"] == pytest.approx(
        mjx.per_seed[0]["final_distance"], abs=1e-3
    )
    csv_path, md_path = write_eval(result, tmp_path)
    assert csv_path.name == "mujoco.csv" and "on mujoco" in md_path.read_text()


def test_scores_use_the_study_reward_whatever_the_training_reward(study, tmp_path):
    """A policy trained on −d keeps the paper's −Σd² return on MJX and MuJoCo C alike."""
    runs, _ = study
    policy = load_policy(runs / "ppo_env1" / "seed_0" / "policy.npz")
    meta = {**policy.meta, "env": {**policy.meta["env"], "reward": "distance"}}
    path = save_policy(
        tmp_path / "policy.npz",
        policy.layers,
        policy.obs_mean,
        policy.obs_var,
        {k: v for k, v in meta.items() if k not in ("format", "format_version")},
    )
    base = evaluate_run(
        policy_run(runs / "ppo_env1" / "seed_0" / "policy.npz"),
        "mjx",
        episodes=5,
        random=False,
    ).per_seed[0]
    for backend in ("mjx", "mujoco"):
        ours = evaluate_run(policy_run(path), backend, episodes=5, random=False).per_seed[0]
        assert ours["return"] == pytest.approx(base["return"], rel=1e-3), backend


# --- bad input ---------------------------------------------------------------------------------


def test_missing_run_and_run_without_policies(study, tmp_path, capsys):
    runs, _ = study
    with pytest.raises(EvalError, match="no run directory .*train --run nope --runs-dir"):
        load_run(tmp_path / "nope")
    empty = tmp_path / "unfinished"
    empty.mkdir()
    shutil.copy(runs / "ppo_env1" / "config.yaml", empty)
    with pytest.raises(EvalError, match="no policy files.*--resume --run unfinished"):
        load_run(empty)
    assert cli.main(["eval", "--run", "nope", "--runs-dir", str(tmp_path)]) == 2
    assert "mjx-reach eval: error: no run directory" in capsys.readouterr().err
    for command in ("report", "robustness"):
        assert cli.main([command, "--runs", " ", "--runs-dir", str(tmp_path)]) == 2
        assert "at least one run name" in capsys.readouterr().err


def test_partial_run_reports_what_it_has(study, tmp_path):
    runs, _ = study
    partial = tmp_path / "partial"
    shutil.copytree(runs / "ppo_env1", partial, ignore=shutil.ignore_patterns("eval"))
    (partial / "seed_1" / "policy.npz").unlink()
    run = load_run(partial)
    assert run.seeds == [0] and run.missing == [1]
    _, md = write_eval(evaluate_run(run, "mjx", episodes=10), tmp_path / "eval")
    assert "seed(s) [1] have no policy file; reported over the 1 seed(s)" in md.read_text()
    paths = make_report([partial], tmp_path / "report", episodes=10, transfer=False)
    assert "seed(s) [1] have no policy file" in paths[0].read_text()


def _rewrite_env(path, **change):
    """Re-save a policy file with its env settings changed (``None`` drops the option)."""
    p = load_policy(path)
    env = {k: v for k, v in {**p.meta["env"], **change}.items() if v is not None}
    meta = {k: v for k, v in p.meta.items() if k not in ("format", "format_version")}
    save_policy(path, p.layers, p.obs_mean, p.obs_var, {**meta, "env": env})


def test_a_seed_from_before_an_env_option_evaluates_with_the_rest(study, tmp_path):
    """A seed file written before an option existed (no ``workspace_penalty``: the env had
    none) evaluates with seeds that store it at its default; another value is refused."""
    runs, _ = study
    run_dir = tmp_path / "older"
    shutil.copytree(runs / "ppo_env1", run_dir, ignore=shutil.ignore_patterns("eval"))
    _rewrite_env(run_dir / "seed_0" / "policy.npz", workspace_penalty=None)
    assert "workspace_penalty" not in load_policy(run_dir / "seed_0" / "policy.npz").meta["env"]
    result = evaluate_run(load_run(run_dir), "mjx", episodes=4)
    assert len(result.per_seed) == 2
    _rewrite_env(run_dir / "seed_1" / "policy.npz", workspace_penalty=5.0)
    with pytest.raises(EvalError, match="differ in architecture or env settings"):
        evaluate_run(load_run(run_dir), "mjx", episodes=4)


def test_policy_for_another_env_and_unknown_backend(study, tmp_path):
    runs, _ = study
    mixed = tmp_path / "mixed"
    shutil.copytree(runs / "ppo_env1", mixed, ignore=shutil.ignore_patterns("eval"))
    shutil.copy(runs / "ppo_env2" / "seed_1" / "policy.npz", mixed / "seed_1")
    with pytest.raises(PolicyFileError, match="trained on 'WidowxReach-Random-v0' but mixed is"):
        load_run(mixed)
    with pytest.raises(PolicyFileError, match="not 'WidowxReach-Random-v0'"):
        load_run(runs / "ppo_env1", env=ENV2)
    with pytest.raises(EvalError, match="unknown backend 'isaac'; choose one of mjx, mujoco"):
        evaluate_run(load_run(runs / "ppo_env1"), "isaac")
