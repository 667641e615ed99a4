"""Domain randomisation, task variants and the robustness table.

Each randomisation is checked for its observable effect (ticks, delay, offsets, noise, dead band,
per-env physics), per-env and per-episode draws, and that with every option off the env is the
nominal program; each task variant runs under jit/vmap with sane values; the table is built
from two tiny runs (one trained-for nominal, one for randomised settings).
"""

from __future__ import annotations

import bench_scripts
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjx_reach
from eval import robustness as robustness_module
from eval.robustness import SETTINGS, robustness, write_robustness
from mjx_reach import task
from mjx_reach.wrappers import AutoReset
from train.common import PolicyExport
from train.export import export_policy

B = 8
ENV2 = "WidowxReach-Random-v0"


def keys(seed: int = 0, n: int = B) -> jax.Array:
    return jax.random.split(jax.random.PRNGKey(seed), n)


def rollout(batched_env, actions, seed=0, **options):
    """States after reset and after each action row (every env gets the same action)."""
    _, reset, step = batched_env(ENV2, **options)
    state = reset(keys(seed))
    states = [state]
    for a in actions:
        state = step(state, jnp.broadcast_to(jnp.asarray(a, jnp.float32), (B, 6)))
        states.append(state)
    return states


def observed_joints(state) -> np.ndarray:
    return np.asarray(state.obs)[:, 3:9]


def test_off_is_the_nominal_program():
    nominal = mjx_reach.make(ENV2)
    off = mjx_reach.make(
        ENV2, **mjx_reach.env_config(ENV2, latency=3, quantize=True).nominal().to_dict()
    )
    assert nominal.info_keys == off.info_keys == ("goal", "target", "ee")
    key, action = jax.random.PRNGKey(0), jnp.full(6, 0.3)
    state = nominal.reset(key)
    assert str(jax.make_jaxpr(nominal.step)(state, action)) == str(
        jax.make_jaxpr(off.step)(state, action)
    )
    assert str(jax.make_jaxpr(nominal.reset)(key)) == str(jax.make_jaxpr(off.reset)(key))


def test_sensor_randomisation_leaves_the_true_trajectory_alone(batched_env):
    actions = np.random.default_rng(0).uniform(-1, 1, (4, 6))
    nominal = rollout(batched_env, actions)
    quantised = rollout(batched_env, actions, quantize=True)
    for a, b in zip(nominal, quantised, strict=True):
        np.testing.assert_array_equal(a.info["ee"], b.info["ee"])
        np.testing.assert_array_equal(a.reward, b.reward)
        np.testing.assert_array_equal(a.info["goal"], b.info["goal"])
    assert not np.array_equal(nominal[-1].obs, quantised[-1].obs)


def test_quantised_joints_are_multiples_of_the_tick_size(batched_env):
    actions = np.random.default_rng(1).uniform(-1, 1, (3, 6))
    for state in rollout(batched_env, actions, quantize=True):
        ticks = (observed_joints(state) - task.TICK_BASE) / task.TICK_SIZE
        np.testing.assert_allclose(ticks, np.round(ticks), atol=2e-3)
    assert task.TICK_SIZE[0] == pytest.approx(2 * np.pi / 4096)  # MX
    assert task.TICK_SIZE[4] == pytest.approx(np.radians(300) / 1024)  # AX
    # the observed end effector is the FK of the observed (quantised) joints
    env = mjx_reach.make(ENV2, quantize=True)
    np.testing.assert_allclose(
        np.asarray(jax.vmap(env._chain.end_effector)(observed_joints(state))),
        np.asarray(state.obs)[:, :3],
        atol=1e-6,
    )


def test_latency_delays_the_first_joint_motion(batched_env):
    states = rollout(batched_env, [np.ones(6)] * 5, latency=3)
    latency = np.asarray(states[0].info["dr"]["latency"])
    assert set(latency) <= {0, 1, 2, 3} and len(set(latency)) > 1
    moved = np.stack([np.any(s.info["target"] != task.RESET_POSE, -1) for s in states[1:]])
    first_motion = np.argmax(moved, axis=0)  # 0-based step index of the first move
    np.testing.assert_array_equal(first_motion, latency)


def test_offsets_shift_observed_joints_by_the_drawn_offset(batched_env):
    states = rollout(batched_env, [np.full(6, 0.5)] * 2, joint_offset=0.05)
    offset = np.asarray(states[0].info["dr"]["offset"])
    assert np.all(np.abs(offset) <= 0.05) and np.all(offset[:, 5] == 0)
    for s in states:
        np.testing.assert_allclose(observed_joints(s) - s.info["target"], offset, atol=1e-6)


def test_noise_std_matches(batched_env):
    _, reset, step = batched_env(ENV2, obs_noise=0.01)
    state = reset(keys(0, 512))
    errors = []
    for _ in range(2):
        state = step(state, jnp.zeros((512, 6)))
        errors.append(np.asarray(state.obs)[:, 3:9] - np.asarray(state.info["target"]))
    errors = np.concatenate(errors)
    assert np.std(errors[:, :5]) == pytest.approx(0.01, rel=0.05)
    assert abs(np.mean(errors[:, :5])) < 1e-3 and np.all(errors[:, 5] == 0)
    assert not np.allclose(errors[:512], errors[512:])  # fresh noise every step


def test_backlash_is_a_dead_band(batched_env):
    actions = np.random.default_rng(2).uniform(-1, 1, (6, 6))
    states = rollout(batched_env, actions, backlash=0.04)
    width = np.asarray(states[0].info["dr"]["backlash"])
    achieved = np.asarray(task.RESET_POSE)[None].repeat(B, 0)
    for s in states[1:]:
        target = np.asarray(s.info["target"])
        achieved = np.clip(achieved, target - width / 2, target + width / 2)
        np.testing.assert_allclose(np.asarray(s.data.qpos), achieved, atol=1e-6)
    assert np.abs(np.asarray(states[-1].data.qpos) - target).max() > 1e-3


def test_draws_differ_per_env_and_per_episode():
    env = AutoReset(mjx_reach.make(ENV2, joint_offset=0.05, latency=2), episode_length=2)
    state = jax.jit(jax.vmap(env.reset))(keys())
    step = jax.jit(jax.vmap(env.step))
    first = np.asarray(state.info["dr"]["offset"])
    assert len({tuple(r) for r in first}) == B
    for _ in range(2):
        state = step(state, jnp.zeros((B, 6)))
    second = np.asarray(state.info["dr"]["offset"])
    assert np.all(np.any(first[:, :5] != second[:, :5], axis=1))
    np.testing.assert_array_equal(state.info["dr"]["queue"], 0.0)  # fresh queue per episode


@pytest.mark.slow
def test_physics_randomisation_and_obstacle_contacts(batched_env):
    """Per-env MJX model arrays are the drawn multiples of the nominal ones; an obstacle on the
    gripper gives MJX contacts and the collision penalty."""
    ee = tuple(float(v) for v in mjx_reach.make(ENV2)._reset_ee)
    options = dict(
        dynamics="position",
        rand_kp=0.3,
        rand_kv=0.3,
        rand_friction=0.05,
        rand_armature=0.3,
        rand_mass=0.3,
        obstacle=True,
        obstacle_pos=ee,
        obstacle_radius=0.02,
        goal="fixed",
    )
    env, reset, step = batched_env("WidowxReach-Fixed-v0", **options)
    state = reset(keys())
    dr = state.info["dr"]
    models = jax.vmap(env._model)(dr)
    nominal = env._mjx_model
    np.testing.assert_allclose(
        models.actuator_gainprm[:, :, 0], nominal.actuator_gainprm[None, :, 0] * dr["kp"], rtol=1e-6
    )
    np.testing.assert_allclose(models.body_mass, nominal.body_mass[None] * dr["mass"], rtol=1e-6)
    np.testing.assert_allclose(models.dof_frictionloss[:, :5], dr["friction"])
    assert np.all(np.asarray(dr["kp"]) >= 0.7) and np.all(np.asarray(dr["kp"]) <= 1.3)
    state = step(state, jnp.zeros((B, 6)))
    joints = np.asarray(state.data.qpos[:, :5])
    assert np.all(np.isfinite(joints)) and len({tuple(np.round(j, 7)) for j in joints}) == B
    np.testing.assert_array_equal(state.metrics["collision"], 1.0)
    d = np.asarray(state.metrics["distance"])
    np.testing.assert_allclose(state.reward, -(d**2) - 1.0, rtol=1e-5)


def test_obstacle_in_kinematic_mode(batched_env):
    ee = tuple(float(v) for v in mjx_reach.make(ENV2)._reset_ee)
    hit = rollout(batched_env, [np.zeros(6)], obstacle=True, obstacle_pos=ee)
    clear = rollout(batched_env, [np.zeros(6)], obstacle=True, obstacle_pos=(0.3, 0.3, 0.1))
    np.testing.assert_array_equal(hit[-1].metrics["collision"], 1.0)
    np.testing.assert_array_equal(clear[-1].metrics["collision"], 0.0)
    np.testing.assert_allclose(hit[-1].reward, clear[-1].reward - 1.0, rtol=1e-6)


def test_orientation_in_observation_and_reward(batched_env):
    states = rollout(batched_env, [np.full(6, 0.5)] * 2, orientation=True, target_axis=(0, 0, 2))
    env = mjx_reach.make(ENV2, orientation=True, target_axis=(0, 0, 2))
    assert env.observation_size == 15
    obs = np.asarray(states[-1].obs)
    assert obs.shape == (B, 15)
    np.testing.assert_allclose(np.linalg.norm(obs[:, 9:12], axis=1), 1.0, atol=1e-5)
    np.testing.assert_allclose(obs[:, 12:15], np.tile([0, 0, 1.0], (B, 1)))
    d = np.asarray(states[-1].metrics["distance"])
    expected = -(d**2) - env.config.orientation_weight * (1.0 - obs[:, 11])
    np.testing.assert_allclose(states[-1].reward, expected, rtol=1e-5)
    with pytest.raises(ValueError, match="orientation"):
        mjx_reach.make(ENV2, orientation=True, obs="dict")


def test_moving_goal_stays_in_the_region(batched_env):
    speed = 0.4
    states = rollout(batched_env, [np.zeros(6)] * 12, obs="goal", goal_speed=speed)
    goals = np.stack([np.asarray(s.info["goal"]) for s in states])
    assert np.all(goals >= task.GOAL_LOW - 1e-6) and np.all(goals <= task.GOAL_HIGH + 1e-6)
    steps = np.linalg.norm(np.diff(goals, axis=0), axis=-1)
    assert np.all(steps <= speed * 0.1 + 1e-6) and np.all(steps[0] > 0.01)
    np.testing.assert_allclose(np.asarray(states[-1].obs)[:, 9:12], goals[-1])
    velocity = np.asarray(states[0].info["goal_velocity"])
    np.testing.assert_allclose(np.linalg.norm(velocity, axis=1), speed, rtol=1e-5)


def test_sparse_reward_threshold(batched_env):
    actions = np.random.default_rng(3).uniform(-1, 1, (3, 6))
    for s in rollout(batched_env, actions, reward="sparse", sparse_threshold=0.1)[1:]:
        d = np.asarray(s.metrics["distance"])
        np.testing.assert_array_equal(s.reward, -(d > 0.1).astype(np.float32))


def test_bad_randomisation_options_are_refused():
    with pytest.raises(ValueError, match="position"):
        mjx_reach.make(ENV2, rand_kp=0.2)
    with pytest.raises(ValueError, match="latency"):
        mjx_reach.make(ENV2, latency=1.5)
    with pytest.raises(ValueError, match=">= 0"):
        mjx_reach.make(ENV2, obs_noise=-0.1)


def _tiny_run(runs_dir, name: str, **options):
    """A one-seed run directory whose policy file is a small random tanh MLP."""
    rng = np.random.default_rng(len(name))
    sizes = [9, 16, 6]
    layers = [
        (rng.normal(0, 0.3, (a, b)), np.zeros(b))
        for a, b in zip(sizes[:-1], sizes[1:], strict=True)
    ]
    export = PolicyExport(layers, np.zeros(9), np.ones(9), False, "tanh", "tanh")
    env_kwargs = {"episode_length": 20, "termination": False, **options}
    export_policy(
        runs_dir / name / "seed_0" / "policy.npz",
        export,
        algorithm="ppo",
        seed=0,
        env_name="WidowxReach-Fixed-v0",
        env_kwargs=env_kwargs,
    )
    return runs_dir / name


def test_robustness_table_from_two_tiny_runs(tmp_path):
    dr = {"quantize": True, "latency": 1, "obs_noise": 0.003}
    runs = [_tiny_run(tmp_path, "nominal"), _tiny_run(tmp_path, "randomized", **dr)]
    rows = robustness(runs, episodes=4, emulator_episodes=1, latency=1)
    assert [r["randomized"] for r in rows] == [False, True]
    for r in rows:
        for s in SETTINGS:
            assert np.isfinite(r[f"{s}/return"]) and r[f"{s}/return"] < 0
            for k in ("success_50mm", "success_20mm", "success_10mm", "success_5mm"):
                assert 0.0 <= r[f"{s}/{k}"] <= 1.0
    _, md = write_robustness(rows, tmp_path / "report", latency=1)
    text = md.read_text()
    assert "| nominal | no |" in text and "| randomized | yes |" in text and "target" in text


def test_the_randomisation_bench_measures_the_robustness_presets(monkeypatch):
    """``bench/randomization.py`` reads ``eval.robustness``'s presets, not a copy of them."""
    bench = bench_scripts.load("randomization")
    monkeypatch.setattr(robustness_module, "PRESET", {"latency": 3})
    monkeypatch.setattr(robustness_module, "PHYSICS_PRESET", {"rand_kp": 0.1})
    full = {"latency": 3, "rand_kp": 0.1}
    assert bench.cases() == {"nominal": {}, "sensors": {"latency": 3}, "full": full}
