"""SB3 baselines: every algorithm trains on both backends and exports a parity-checked file."""

from __future__ import annotations

import csv
import json
import pickle

import numpy as np
import pytest
from numerics import assert_forward_parity, forward_error_bound

from hardware.policy import load_policy
from train import algos, runner, sb3
from train.cli import main
from train.config import RunConfig
from train.platform import usable_cores

BACKENDS = ("mujoco", "pybullet")


def _run(tmp_path, algo, backend, steps=200):
    obs = "dict" if algo.endswith("_her") else "paper"
    run = RunConfig(
        algo=algo,
        obs=obs,
        total_steps=steps,
        run=f"{algo}_{backend}",
        runs_dir=str(tmp_path),
        eval_episodes=2,
    )
    small = {"backend": backend, "log_every": 100, "hidden": (32, 32)}
    if not sb3.on_policy(algo):
        small.update(learning_starts=100, buffer_size=1000, batch_size=32)
    if algo in ("sb3_ppo", "sb3_trpo"):
        small.update(n_steps=16, batch_size=32)
    cfg = sb3.config_class(algo)(**small)
    return run, cfg, runner.train(run, cfg, quiet=True)


def _observations(run, backend, n=40):
    """Observations of a random walk, raw (as the robot PC builds them)."""
    env = sb3.make_gym_env(run, backend)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=1)
    out = [obs]
    for _ in range(n - 1):
        obs, *_ = env.step(rng.uniform(-1, 1, 6))
        out.append(obs)
    env.close()
    return sb3._stack(out)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("algo", sorted(n for n, a in algos.ALGOS.items() if not a.is_jax))
def test_trains_and_exports_parity(tmp_path, algo, backend):
    run, cfg, summary = _run(tmp_path, algo, backend)
    seed_dir = tmp_path / run.run / "seed_0"
    assert summary["eval"][0]["episodes"] == 2
    assert summary["backend"] == backend
    policy = load_policy(seed_dir / "policy.npz", env=run.env, obs_layout=run.obs)
    assert policy.meta["algorithm"] == algo
    env = sb3.make_vec_env(run, cfg) if algo.endswith("_her") else None  # HER's buffer needs it
    model = sb3.sb3_class(algo).load(seed_dir / "model.zip", env=env, device="cpu")
    with open(seed_dir / "vecnormalize.pkl", "rb") as f:
        vecnorm = pickle.load(f)
    assert policy.meta["obs_norm"] == {
        "enabled": True,
        "eps": vecnorm.epsilon,
        "clip": vecnorm.clip_obs,
    }
    rms = vecnorm.obs_rms  # the file carries VecNormalize's statistics, in policy_input()'s order
    stats = [rms[k] for k in sorted(rms)] if isinstance(rms, dict) else [rms]
    np.testing.assert_array_equal(policy.obs_mean, np.concatenate([s.mean for s in stats]))
    np.testing.assert_array_equal(policy.obs_var, np.concatenate([s.var for s in stats]))
    assert np.all(policy.obs_var != 1.0)  # statistics of the training, not the identity
    obs = _observations(run, backend)
    expected, _ = model.predict(vecnorm.normalize_obs(obs), deterministic=True)
    # VecNormalize works in float64; SB3's network in float32, then predict() clips (exact) or,
    # after a tanh, maps back from [-1, 1] with unscale_action.
    bound = forward_error_bound(
        policy, obs, normalized_in_float64=True, sb3_unscale=policy.meta["squash"] == "tanh"
    )
    assert_forward_parity(expected, policy.act(obs), bound, err_msg=f"{algo}/{backend}")


@pytest.mark.slow
def test_cli_run_layout_two_seeds(tmp_path):
    """``mjx-reach train --algo sb3_a2c`` writes the JAX runner's layout, seeds in two processes."""
    code = main(
        [
            "train",
            "--algo",
            "sb3_a2c",
            "--seeds",
            "2",
            "--steps",
            "400",
            "--run",
            "r",
            "--runs-dir",
            str(tmp_path),
            "--quiet",
            "--set",
            "eval_episodes=3",
            "--set",
            "log_every=200",
        ]
    )
    assert code == 0
    run_dir = tmp_path / "r"
    assert {p.name for p in run_dir.iterdir()} >= {"config.yaml", "versions.json", "summary.json"}
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["seeds"] == [0, 1]
    assert summary["parallel_processes"] == min(2, usable_cores())
    assert summary["algo_config"]["num_envs"] == 8 and summary["algo_config"]["n_steps"] == 5
    for key in ("train_wall_s", "eval", "eval_mean", "eval_std"):
        assert key in summary
    assert summary["eval_mean"]["episodes"] == 3
    for seed in (0, 1):
        with open(run_dir / f"seed_{seed}" / "curve.csv") as f:
            rows = list(csv.DictReader(f))
        assert [int(r["env_steps"]) for r in rows] == [200, 400]
        assert {"env_steps", "wall_time", "return", "success_50mm", "success_5mm"} <= set(rows[0])
        assert (run_dir / f"seed_{seed}" / "tb").is_dir()
        load_policy(run_dir / f"seed_{seed}" / "policy.npz")


def test_unknown_key_names_valid_ones(tmp_path, capsys):
    code = main(["train", "--algo", "sb3_trpo", "--runs-dir", str(tmp_path), "--set", "n_stepz=4"])
    assert code == 2
    assert "cg_damping" in capsys.readouterr().err


def test_sb3_refuses_dict_base_whose_networks_it_cannot_build():
    """SB3's MultiInputPolicy reads a dict's own values; a ``dict_base`` file would tell the
    robot PC to read it as ``goal_base``, so the run stops before any training."""
    run = RunConfig(algo="sb3_sac_her", env="WidowxReach-Random-v0", obs="dict_base", seeds=1)
    with pytest.raises(ValueError, match="obs='dict_base'.*use obs='dict'"):
        sb3.train_seeds(run, sb3.config_class("sb3_sac_her")())
