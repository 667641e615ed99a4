"""The training system with PPO: configs, batched seeds, resume, NaN guard, export, learning."""

from __future__ import annotations

import csv
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import yaml
from numerics import assert_forward_parity, forward_error_bound

from hardware import observation
from hardware.policy import FORMAT_VERSION, PolicyFileError, load_policy
from train import cli
from train.common import init_batch, make_env, policy_input
from train.config import ConfigError, RunConfig, resolve
from train.loop import finite_flags, newly_diverged
from train.ppo import PPO, PPOConfig, gae
from train.runner import NotFinite, load_config, train

TINY = dict(
    num_envs=16, rollout_len=8, minibatches=2, epochs=2, updates_per_chunk=2, hidden=(16, 16)
)
STEPS_PER_CHUNK = 16 * 8 * 2


def tiny_run(tmp_path, name, chunks=2, seeds=1, seed=0, **algo):
    run = RunConfig(
        algo="ppo",
        env="WidowxReach-Fixed-v0",
        obs="paper",
        seeds=seeds,
        seed=seed,
        total_steps=chunks * STEPS_PER_CHUNK,
        run=name,
        runs_dir=str(tmp_path),
        eval_episodes=8,
    )
    return run, PPOConfig(**{**TINY, **algo})


def read_curve(path):
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One tiny two-seed run shared by the export and layout tests."""
    tmp = tmp_path_factory.mktemp("runs")
    run, cfg = tiny_run(tmp, "shared", seeds=2)
    summary = train(run, cfg, quiet=True)
    return tmp / "shared", summary


def test_run_directory_layout(trained):
    run_dir, summary = trained
    for name in ("config.yaml", "versions.json", "summary.json"):
        assert (run_dir / name).is_file()
    for seed in (0, 1):
        rows = read_curve(run_dir / f"seed_{seed}" / "curve.csv")
        assert [r["env_steps"] for r in rows] == [STEPS_PER_CHUNK, 2 * STEPS_PER_CHUNK]
        assert {"return", "success_50mm", "success_5mm", "policy_loss", "wall_time"} <= set(rows[0])
        assert (run_dir / f"seed_{seed}" / "policy.npz").is_file()
        assert any((run_dir / f"seed_{seed}" / "tb").iterdir())
    assert summary["seeds"] == [0, 1]
    assert summary["eval"][0]["episodes"] == 8
    for seed in (0, 1):  # the batched run's wall time is every seed's, in its policy file too
        meta = load_policy(run_dir / f"seed_{seed}" / "policy.npz").meta
        assert meta["metrics"]["train_wall_s"] == summary["train_wall_s"]
    assert summary["amortised_wall_s_per_seed"] == pytest.approx(summary["train_wall_s"] / 2)
    saved = json.loads((run_dir / "summary.json").read_text())
    assert saved["eval_mean"]["return"] == pytest.approx(summary["eval_mean"]["return"])


def test_exported_policy_matches_trainer(trained):
    run_dir, _ = trained
    run, cfg = load_config(run_dir)
    env = make_env(run.env, run.env_kwargs())
    trainer = PPO(env, cfg)
    state = jax.vmap(trainer.init)(
        jnp.stack([jax.random.PRNGKey(s) for s in (0, 1)]),
        jax.tree.map(lambda x: jnp.stack([x, x]), cfg.hyper()),
    )
    from train.checkpoint import Checkpointer

    _, state = Checkpointer(run_dir / "checkpoints").restore(state)
    seed_state = jax.tree.map(lambda x: x[1], state)
    obs = np.random.default_rng(0).uniform(-1.0, 1.0, size=(1000, 9))
    expected = np.asarray(trainer.act(seed_state, jnp.asarray(obs, dtype=jnp.float32)))
    policy = load_policy(
        run_dir / "seed_1" / "policy.npz", env="WidowxReach-Fixed-v0", obs_layout="paper"
    )
    assert_forward_parity(expected, policy.act(obs), forward_error_bound(policy, obs))
    assert policy.meta["algorithm"] == "ppo" and policy.meta["seed"] == 1
    assert policy.meta["env"]["action_bounds"] == [0.05, 0.025, 0.025, 0.025, 0.05, 0.0005]


def test_policy_file_for_other_env_or_version_is_refused(trained, tmp_path):
    run_dir, _ = trained
    path = run_dir / "seed_0" / "policy.npz"
    with pytest.raises(PolicyFileError, match="WidowxReach-Random-v0"):
        load_policy(path, env="WidowxReach-Random-v0")
    with pytest.raises(PolicyFileError, match="'goal'"):
        load_policy(path, obs_layout="goal")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta"]))
    meta["format_version"] = FORMAT_VERSION + 1
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(tmp_path / "future.npz", **arrays)
    with pytest.raises(PolicyFileError, match="format version"):
        load_policy(tmp_path / "future.npz")


@pytest.mark.slow
def test_batched_seeds_equal_single_seed_runs(tmp_path):
    run, cfg = tiny_run(tmp_path, "pair", seeds=2)
    train(run, cfg, quiet=True)
    alone, cfg1 = tiny_run(tmp_path, "alone", seed=1)
    train(alone, cfg1, quiet=True)
    batched = read_curve(tmp_path / "pair" / "seed_1" / "curve.csv")
    single = read_curve(tmp_path / "alone" / "seed_1" / "curve.csv")
    for row_b, row_s in zip(batched, single, strict=True):
        for key in ("policy_loss", "value_loss", "entropy", "approx_kl"):
            assert row_b[key] == pytest.approx(row_s[key], rel=1e-4, abs=1e-6), key
    other = read_curve(tmp_path / "pair" / "seed_0" / "curve.csv")
    assert other[0]["policy_loss"] != pytest.approx(batched[0]["policy_loss"], rel=1e-3)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_init_batch_equals_the_vmapped_init(algo):
    """The runner builds seeds' states one at a time (a vmapped init can deadlock jaxlib's CPU
    QR kernels); the states are those of ``jax.vmap(trainer.init)``."""
    from train.algos import trainer_class

    cls = trainer_class(algo)
    small = TINY if algo == "ppo" else dict(num_envs=4, buffer_size=64, hidden=(8, 8))
    cfg = cls.Config(**small)
    trainer = cls(make_env("WidowxReach-Fixed-v0", {"obs": "goal"}), cfg)
    keys = jnp.stack([jax.random.PRNGKey(s) for s in (3, 4)])
    hyper = jax.tree.map(lambda x: jnp.broadcast_to(x, (2,)), cfg.hyper())
    ours, ref = init_batch(trainer, keys, hyper), jax.jit(jax.vmap(trainer.init))(keys, hyper)
    assert jax.tree.structure(ours) == jax.tree.structure(ref)
    for a, b in zip(jax.tree.leaves(ours), jax.tree.leaves(ref), strict=True):
        if jnp.issubdtype(a.dtype, jax.dtypes.prng_key):
            a, b = jax.random.key_data(a), jax.random.key_data(b)
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-6)


@pytest.mark.slow
def test_resume_continues_with_the_same_curve(tmp_path):
    full, cfg = tiny_run(tmp_path, "full", chunks=4, lr_schedule="constant")
    train(full, cfg, quiet=True)
    half, cfg = tiny_run(tmp_path, "half", chunks=2, lr_schedule="constant")
    train(half, cfg, quiet=True)
    run, algo = load_config(tmp_path / "half")
    run = RunConfig(**{**run.to_dict(), "total_steps": 4 * STEPS_PER_CHUNK})
    train(run, algo, resume=True, quiet=True)
    resumed = read_curve(tmp_path / "half" / "seed_0" / "curve.csv")
    straight = read_curve(tmp_path / "full" / "seed_0" / "curve.csv")
    assert [r["env_steps"] for r in resumed] == [r["env_steps"] for r in straight]
    for a, b in zip(resumed, straight, strict=True):
        assert a["policy_loss"] == pytest.approx(b["policy_loss"], rel=1e-4, abs=1e-7)
        assert a["value_loss"] == pytest.approx(b["value_loss"], rel=1e-4, abs=1e-7)


@pytest.mark.slow
def test_non_finite_loss_stops_and_keeps_last_checkpoint(tmp_path):
    run, cfg = tiny_run(tmp_path, "nan")
    train(run, cfg, quiet=True)
    config = yaml.safe_load((tmp_path / "nan" / "config.yaml").read_text())
    config["algo"]["learning_rate"] = 1e30  # valid, but the weights overflow in a chunk
    config["run"]["total_steps"] = 4 * STEPS_PER_CHUNK
    (tmp_path / "nan" / "config.yaml").write_text(yaml.safe_dump(config))
    run, algo = load_config(tmp_path / "nan")
    policy = tmp_path / "nan" / "seed_0" / "policy.npz"
    policy.unlink()
    with pytest.raises(NotFinite, match=r"seed 0: .* is not finite at env step 768") as stop:
        train(run, algo, resume=True, quiet=True)
    assert "checkpoint at env step 512 kept" in str(stop.value) and "--resume" in str(stop.value)
    from train.checkpoint import Checkpointer

    assert Checkpointer(tmp_path / "nan" / "checkpoints").latest() == 2
    load_policy(policy)  # the last good checkpoint's policy, exported


def test_config_precedence_and_errors(tmp_path):
    base = RunConfig(algo="ppo", env="WidowxReach-Random-v0")
    run, cfg = resolve(
        PPOConfig,
        base,
        [{"num_envs": 32}, {"learning_rate": "1e-3"}],
        "WidowxReach-Random-v0",
        "goal",
    )
    assert cfg.num_envs == 32 and cfg.learning_rate == pytest.approx(1e-3)
    assert run.total_steps == 5_000_000  # from the bundled YAML's env section
    with pytest.raises(ConfigError, match="unknown key 'lr'.*learning_rate"):
        resolve(PPOConfig, base, [{"lr": 1}], "WidowxReach-Random-v0", "goal")
    with pytest.raises(ConfigError, match="num_envs='many'"):
        resolve(PPOConfig, base, [{"num_envs": "many"}], "WidowxReach-Random-v0", "goal")
    with pytest.raises(ValueError, match="unknown env"):
        resolve(PPOConfig, RunConfig(env="Nope-v0"), [], "Nope-v0", "paper")


def test_cli_reports_bad_input(capsys, tmp_path):
    assert cli.main(["train", "--algo", "nope", "--runs-dir", str(tmp_path)]) == 2
    assert "unknown algorithm 'nope'" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("WidowxReach-Fixed-v0: [1, 2")
    assert cli.main(["train", "--hparams", str(bad), "--runs-dir", str(tmp_path)]) == 2
    assert "not valid YAML" in capsys.readouterr().err
    assert cli.main(["train", "--resume", "--run", "missing", "--runs-dir", str(tmp_path)]) == 2
    assert "no config.yaml" in capsys.readouterr().err


def test_gae_matches_hand_computation():
    rewards = jnp.array([[1.0], [1.0], [1.0]])
    values = jnp.array([[0.5], [0.5], [0.5]])
    next_values = jnp.array([[0.5], [0.5], [2.0]])
    terminations = jnp.array([[0.0], [1.0], [0.0]])
    dones = jnp.array([[0.0], [1.0], [1.0]])  # step 1 terminates, step 2 is truncated
    adv, target = gae(rewards, values, next_values, terminations, dones, 0.9, 0.5)
    d2 = 1.0 + 0.9 * 2.0 - 0.5  # truncated: bootstrap from the terminal observation
    d1 = 1.0 - 0.5  # terminated: no bootstrap
    d0 = 1.0 + 0.9 * 0.5 - 0.5
    np.testing.assert_allclose(adv[:, 0], [d0 + 0.45 * d1, d1, d2], rtol=1e-6)
    np.testing.assert_allclose(target, adv + values, rtol=1e-6)


def test_policy_input_reads_dict_in_sorted_key_order_and_dict_base_as_goal_base():
    """``dict``: achieved_goal, desired_goal, observation; ``dict_base``: the same dict read as
    the goal_base vector the env gives for that state, in JAX as on the robot PC."""
    obs = {
        "observation": jnp.ones(9),
        "desired_goal": jnp.full(3, 2.0),
        "achieved_goal": jnp.full(3, 3.0),
    }
    flat = observation.policy_input("dict", obs, jnp)
    np.testing.assert_array_equal(flat[:3], 3.0)
    np.testing.assert_array_equal(flat[3:6], 2.0)
    key = jax.random.split(jax.random.PRNGKey(5), 4)
    envs = {
        obs: make_env("WidowxReach-Random-v0", {"obs": obs}) for obs in ("dict_base", "goal_base")
    }
    states = {obs: jax.vmap(env.reset)(key) for obs, env in envs.items()}
    step = jnp.full((4, 6), 0.7)
    states = {obs: jax.vmap(envs[obs].step)(s, step) for obs, s in states.items()}
    read = policy_input(envs["dict_base"], states["dict_base"].obs)
    np.testing.assert_allclose(read, states["goal_base"].obs, atol=1e-6)
    raw = jax.tree.map(np.asarray, states["dict_base"].obs)
    np.testing.assert_allclose(observation.policy_input("dict_base", raw), read, atol=1e-6)
    assert read.shape[-1] == observation.SIZES["dict_base"]


@pytest.mark.slow
def test_ppo_learns_fixed_goal(tmp_path):
    run = RunConfig(
        env="WidowxReach-Fixed-v0",
        obs="paper",
        total_steps=400_000,
        run="learn",
        runs_dir=str(tmp_path),
        eval_episodes=20,
    )
    cfg = PPOConfig(init_log_std=-1.0)
    summary = train(run, cfg, quiet=True)
    first = read_curve(tmp_path / "learn" / "seed_0" / "curve.csv")[0]
    assert summary["eval_mean"]["success_50mm"] >= 0.9
    assert summary["eval_mean"]["return"] > first["return"] + 0.2


def test_non_finite_parameter_names_its_seed_and_leaf():
    from flax import struct

    @struct.dataclass
    class State:
        policy: dict
        steps: jax.Array

    state = State({"w": jnp.array([[1.0, 2.0], [jnp.nan, 1.0]])}, jnp.array([1, 2]))
    nan2 = jnp.full(2, jnp.nan)  # no episode ended: not a divergence
    flags = jax.device_get(finite_flags(state, {"policy_loss": jnp.zeros(2), "return": nan2}))
    assert set(flags) == {"policy_loss", "parameter .policy['w']"}
    rows = ["seed 3", "seed 4"]
    assert newly_diverged(flags, np.zeros(2, bool), rows, 10) == {
        "seed 4": "parameter .policy['w'] is not finite at env step 10"
    }
    assert newly_diverged(flags, np.array([False, True]), rows, 10) == {}  # already frozen
    ok = State({"w": jnp.ones((2, 2))}, state.steps)
    flags = jax.device_get(finite_flags(ok, {"policy_loss": jnp.array([0.0, jnp.inf])}))
    assert newly_diverged(flags, np.zeros(2, bool), rows, 10) == {
        "seed 4": "policy_loss is not finite at env step 10"
    }


def test_a_diverging_seed_is_frozen_at_its_last_finite_state_and_the_others_train_on():
    """Row 1's learning rate overflows its weights in the first chunk: it keeps its initial
    state (its last finite one) and is named in ``diverged``, while row 0 trains all three
    chunks; once every row has diverged the loop stops."""
    from train import loop
    from train.common import init_batch, make_env
    from train.ppo import PPO

    trainer = PPO(make_env("WidowxReach-Fixed-v0", {"obs": "paper"}), PPOConfig(**TINY))
    keys = jnp.stack([jax.random.PRNGKey(s) for s in (0, 1)])
    hyper = jax.tree.map(lambda x: jnp.broadcast_to(x, (2,)), trainer.cfg.hyper())
    hyper["learning_rate"] = jnp.array([3e-4, 1e30], jnp.float32)
    start = jax.device_get(init_batch(trainer, keys, hyper))
    seen = []
    result = loop.train(trainer, hyper, keys, 3, progress_fn=seen.append, row_names=["a", "b"])
    assert list(result.diverged) == ["b"]
    assert result.diverged["b"].endswith(f"is not finite at env step {STEPS_PER_CHUNK}")
    assert seen[0].diverged == result.diverged and seen[1].diverged == {}
    final = jax.device_get(result.state)
    moved = [
        not np.array_equal(a[i], b[i])
        for a, b in zip(jax.tree.leaves(final.policy), jax.tree.leaves(start.policy), strict=True)
        for i in (0, 1)
    ]
    assert any(moved[0::2]) and not any(moved[1::2])  # a trained, b kept its start
    assert all(np.isfinite(x).all() for x in jax.tree.leaves(final) if x.dtype.kind == "f")
    assert np.isnan(seen[-1].metrics["policy_loss"][1]) and np.isfinite(
        seen[-1].metrics["policy_loss"][0]
    )
    hyper["learning_rate"] = jnp.array([1e30, 1e30], jnp.float32)
    with pytest.raises(
        loop.NonFiniteError, match=rf"a: .* is not finite at env step {STEPS_PER_CHUNK}"
    ):
        loop.train(trainer, hyper, keys, 3, row_names=["a", "b"])
