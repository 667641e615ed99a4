"""The JAX reaching env: every registered env × obs layout × dynamics, the task rules checked
against NumPy forward kinematics, ``AutoReset`` and the Brax adapter."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjx_reach
from hardware import observation, rules, widowx
from hardware.kinematics import end_effector
from hardware.metrics import threshold_key
from mjx_reach import task
from mjx_reach.wrappers import AutoReset, brax_env

B = 4
COMBOS = [
    (n, o, d)
    for n in mjx_reach.ENVS
    for o in task.OBS_LAYOUTS
    for d in task.DYNAMICS
    if not (o == "goal_base" and d == "position")  # goal_base is goal's values turned (below)
    and o != "dict_base"  # dict's env; only the policy's reading of it differs (test_train.py)
]
RESET_EE = tuple(float(v) for v in end_effector(task.RESET_POSE))
METRICS = {"distance", "rejected", *(f"success_{threshold_key(t)}" for t in task.THRESHOLDS)}


def keys(seed: int = 0) -> jax.Array:
    return jax.random.split(jax.random.PRNGKey(seed), B)


def uniform_actions(rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
    return rng.uniform(-scale, scale, size=(B, 6)).astype(np.float32)


def joints_of(state) -> np.ndarray:
    obs = state.obs["observation"] if isinstance(state.obs, dict) else state.obs
    return np.asarray(obs)[:, 3:9]


def assert_finite(tree) -> None:
    for leaf in jax.tree.leaves(tree):
        leaf = np.asarray(leaf)
        if np.issubdtype(leaf.dtype, np.floating):
            assert np.all(np.isfinite(leaf))


@pytest.mark.parametrize("name,obs,dynamics", COMBOS)
def test_reset_and_step_batched(batched_env, name, obs, dynamics):
    """jit(vmap(reset/step)) keeps its shapes, never produces NaN, pays −d² of the distance it
    reports and flags success within each radius."""
    env, reset, step = batched_env(name, obs=obs, dynamics=dynamics)
    rng = np.random.default_rng(0)
    state = reset(keys())
    for _ in range(3 if dynamics == "kinematic" else 2):
        state = step(state, uniform_actions(rng))
        assert_finite(state)
        size = env.observation_size
        if isinstance(size, dict):
            assert {k: v.shape for k, v in state.obs.items()} == {
                k: (B, n) for k, n in size.items()
            }
        else:
            assert state.obs.shape == (B, size)
        assert state.reward.shape == state.done.shape == (B,)
        assert set(state.metrics) == METRICS
        assert all(v.shape == (B,) for v in state.metrics.values())
        d = np.asarray(state.metrics["distance"])  # the study's reward, −d², of that distance
        np.testing.assert_allclose(np.asarray(state.reward), -(d**2), rtol=1e-5, atol=1e-7)
        for t in task.THRESHOLDS:
            flag = np.asarray(state.metrics[f"success_{threshold_key(t)}"])
            np.testing.assert_array_equal(flag, (d <= t).astype(flag.dtype))
    goal = np.asarray(state.info["goal"])
    if env.config.goal == "fixed":
        np.testing.assert_allclose(goal, np.broadcast_to(task.FIXED_GOAL, (B, 3)))
    else:
        assert np.all((goal >= task.GOAL_LOW) & (goal <= task.GOAL_HIGH))
        assert len(np.unique(goal[:, 0])) == B


def test_goal_base_is_the_goal_layout_turned_into_the_base_frame(batched_env):
    """The JAX env's goal_base equals the robot PC's NumPy assembly and the goal layout's
    vectors rotated by −θ1 (lengths and heights kept); by hand, a goal where the arm faces
    reads straight ahead and one behind it reads behind."""
    _, reset_b, step_b = batched_env("WidowxReach-Random-v0", obs="goal_base")
    _, reset_w, step_w = batched_env("WidowxReach-Random-v0", obs="goal")
    rng = np.random.default_rng(4)
    turned, world = reset_b(keys()), reset_w(keys())
    for _ in range(3):
        actions = uniform_actions(rng)
        turned, world = step_b(turned, actions), step_w(world, actions)
    b, w = np.asarray(turned.obs), np.asarray(world.obs)
    np.testing.assert_allclose(b[:, :9], w[:, :9], atol=1e-6)
    for vec in (slice(9, 12), slice(12, 15)):
        np.testing.assert_allclose(
            np.linalg.norm(b[:, vec], axis=1), np.linalg.norm(w[:, vec], axis=1), atol=1e-6
        )
        np.testing.assert_allclose(b[:, vec][:, 2], w[:, vec][:, 2], atol=1e-6)
    goals = np.asarray(turned.info["goal"])
    expected = [observation.build("goal_base", j, g) for j, g in zip(b[:, 3:9], goals, strict=True)]
    np.testing.assert_allclose(b, np.stack(expected), atol=1e-5)

    pose = np.asarray(task.RESET_POSE, dtype=np.float64)
    facing_y = np.r_[np.pi / 2, pose[1:]]
    ahead = observation.build("goal_base", facing_y, [0.0, 0.1, 0.3])[9:12]
    np.testing.assert_allclose(ahead, [0.1, 0.0, 0.3], atol=1e-12)
    behind = observation.build("goal_base", np.r_[0.0, pose[1:]], [-0.1, 0.0, 0.3])[9:12]
    np.testing.assert_allclose(behind, [-0.1, 0.0, 0.3], atol=1e-12)
    left = observation.build("goal_base", np.r_[np.pi, pose[1:]], [0.0, 0.1, 0.3])[9:12]
    np.testing.assert_allclose(left, [0.0, -0.1, 0.3], atol=1e-12)  # facing −x, +y is its right


def test_reset_and_step_unbatched():
    env = mjx_reach.make("WidowxReach-Fixed-v0")
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    state = jax.jit(env.step)(state, jnp.ones(6))
    assert state.obs.shape == (9,) and state.reward.shape == () and state.done.shape == ()
    np.testing.assert_allclose(state.obs[:3], end_effector(state.obs[3:9]), atol=1e-5)
    assert env.action_size == 6


@pytest.mark.parametrize("dynamics", task.DYNAMICS)
def test_reward_is_negative_squared_distance(batched_env, dynamics):
    """Dense reward = −‖p_e − p_g‖² with p_e from NumPy FK of the observed joints."""
    _, reset, step = batched_env("WidowxReach-Random-v0", obs="paper", dynamics=dynamics)
    rng = np.random.default_rng(1)
    state = reset(keys(1))
    for _ in range(3 if dynamics == "kinematic" else 2):
        state = step(state, uniform_actions(rng))
        ee = end_effector(joints_of(state))
        goal = np.asarray(state.info["goal"])
        np.testing.assert_allclose(np.asarray(state.obs)[:, :3], ee, atol=1e-5)
        np.testing.assert_allclose(state.reward, -np.sum((ee - goal) ** 2, axis=-1), atol=1e-6)


def extreme_actions(rng: np.random.Generator, t: int) -> np.ndarray:
    """Four lanes: uniform, random ±5 (clipped to ±1), the shoulder pushed forward until the
    workspace stops it, and a base/wrist/gripper sweep up then down that reaches the target
    limits without leaving the workspace."""
    sweep = np.array([1, 0, 0, 0, 1, 1], np.float32) * (1 if t < 70 else -1)
    return np.stack(
        [rng.uniform(-1, 1, 6), rng.choice([-5.0, 5.0], 6), [0, 1, 0, 0, 0, 0], sweep]
    ).astype(np.float32)


def test_kinematic_targets_stay_in_limits_and_rejections_hold(batched_env):
    """Targets stay inside the target limits; a move is rejected exactly when NumPy FK puts its
    end effector outside the workspace, and a rejected move leaves the joints unchanged."""
    _, reset, step = batched_env("WidowxReach-Fixed-v0", obs="paper", dynamics="kinematic")
    rng = np.random.default_rng(2)
    state = reset(keys())
    rejections = 0
    seen_low, seen_high = np.full(6, np.inf), np.full(6, -np.inf)
    for t in range(200):
        before = joints_of(state)
        action = extreme_actions(rng, t)
        state = step(state, action)
        joints, rejected = joints_of(state), np.asarray(state.metrics["rejected"])
        assert np.all(joints >= task.TARGET_LOW) and np.all(joints <= task.TARGET_HIGH)
        np.testing.assert_array_equal(joints, np.asarray(state.info["target"]))
        ee = end_effector(task.apply_action(before, action, end_effector, np).proposal)
        clear = (
            np.min(
                np.abs(
                    np.concatenate([ee - task.WORKSPACE_LOW, task.WORKSPACE_HIGH - ee], axis=-1)
                ),
                axis=-1,
            )
            > 1e-5
        )
        expected = ~rules.in_box(ee, task.WORKSPACE_LOW, task.WORKSPACE_HIGH)
        np.testing.assert_array_equal((rejected > 0)[clear], expected[clear])
        np.testing.assert_array_equal(joints[rejected > 0], before[rejected > 0])
        rejections += int(rejected.sum())
        seen_low, seen_high = (
            np.minimum(seen_low, joints.min(0)),
            np.maximum(seen_high, joints.max(0)),
        )
    assert rejections > 100
    for i in (0, 4, 5):  # the sweep lane reaches these target limits
        assert seen_high[i] == pytest.approx(task.TARGET_HIGH[i], abs=1e-6)


def test_position_joints_stay_in_limits(batched_env):
    env, reset, step = batched_env("WidowxReach-Fixed-v0", obs="paper", dynamics="position")
    model = mjx_reach.model.load_model()
    low = np.r_[model.jnt_range[:5, 0], 0.0] - 0.01
    high = np.r_[model.jnt_range[:5, 1], model.jnt_range[5, 1]] + 0.01
    rng = np.random.default_rng(3)
    state = reset(keys())
    for t in range(60):
        state = step(state, extreme_actions(rng, t))
        joints, target = joints_of(state), np.asarray(state.info["target"])
        assert np.all(target >= task.TARGET_LOW) and np.all(target <= task.TARGET_HIGH)
        assert np.all(joints >= low) and np.all(joints <= high)
    assert_finite(state)


def test_position_step_tracked_within_100ms(batched_env):
    """From rest, a full-size step of every joint target is tracked to 1 mm of end-effector
    position by the end of one 100 ms control step."""
    env, reset, step = batched_env("WidowxReach-Fixed-v0", obs="paper", dynamics="position")
    assert env.config.ctrl_dt == pytest.approx(0.1)
    actions = np.array(
        [[1, 1, 1, 1, 1, 1], [-1, -1, -1, -1, -1, -1], [1, -1, 1, -1, 1, 0], [-1, 1, 1, 1, 0, 0]],
        np.float32,
    )
    state = step(reset(keys()), actions)
    target = task.apply_action(task.RESET_POSE, actions, end_effector, np).proposal
    np.testing.assert_array_equal(np.asarray(state.metrics["rejected"]), 0.0)
    error = np.linalg.norm(np.asarray(state.info["ee"]) - end_effector(target), axis=-1)
    assert np.all(error < 1e-3), error


@pytest.mark.parametrize("termination", [True, False])
def test_early_termination(batched_env, termination):
    """A goal at the reset end effector is reached by a zero action: done only with
    ``termination``; AutoReset then reports a length-1 episode that the task (not time) ended."""
    env, reset, step = batched_env(
        "WidowxReach-Fixed-v0", fixed_goal=RESET_EE, termination=termination
    )
    state = step(reset(keys()), np.zeros((B, 6), np.float32))
    assert np.all(np.asarray(state.metrics["distance"]) < widowx.EARLY_STOP_DISTANCE)
    np.testing.assert_array_equal(state.done, float(termination))
    auto = AutoReset(env)
    state = jax.jit(jax.vmap(auto.step))(jax.jit(jax.vmap(auto.reset))(keys()), jnp.zeros((B, 6)))
    np.testing.assert_array_equal(state.done, float(termination))
    np.testing.assert_array_equal(state.info["truncation"], 0.0)
    np.testing.assert_array_equal(state.info["steps"], 0.0 if termination else 1.0)
    if termination:
        np.testing.assert_array_equal(state.info["final"]["length"], 1.0)


@pytest.mark.parametrize("name", list(mjx_reach.ENVS))
def test_auto_reset_time_limit(name):
    """Episodes end after 100 steps with ``truncation``; the next starts from the reset pose with
    a new goal (random env); ``final`` and ``final_obs`` describe the finished episode."""
    env = AutoReset(mjx_reach.make(name, obs="goal", termination=False))
    assert env.episode_length == 100
    reset, step = jax.jit(jax.vmap(env.reset)), jax.jit(jax.vmap(env.step))
    rng = np.random.default_rng(4)
    state = reset(keys())
    first_goal = np.asarray(state.info["goal"])
    total = np.zeros(B)
    for t in range(1, 101):
        state = step(state, uniform_actions(rng, 0.5))
        total += np.asarray(state.reward)
        if t < 100:
            np.testing.assert_array_equal(state.done, 0.0)
            np.testing.assert_array_equal(state.info["steps"], t)
    np.testing.assert_array_equal(state.done, 1.0)
    np.testing.assert_array_equal(state.info["truncation"], 1.0)
    np.testing.assert_array_equal(state.info["steps"], 0.0)
    np.testing.assert_array_equal(state.info["episode_return"], 0.0)
    final = {k: np.asarray(v) for k, v in state.info["final"].items()}
    np.testing.assert_allclose(final["return"], total, rtol=1e-4)
    np.testing.assert_array_equal(final["length"], 100.0)
    np.testing.assert_array_equal(final["distance"], state.metrics["distance"])
    assert set(final) == {"return", "length", *METRICS}
    final_obs, obs, goal = (
        np.asarray(state.info["final_obs"]),
        np.asarray(state.obs),
        np.asarray(state.info["goal"]),
    )
    np.testing.assert_array_equal(final_obs[:, 9:12], first_goal)
    np.testing.assert_array_equal(obs[:, 9:12], goal)
    np.testing.assert_allclose(obs[:, :3], np.broadcast_to(RESET_EE, (B, 3)), atol=1e-6)
    np.testing.assert_allclose(obs[:, 3:9], np.broadcast_to(task.RESET_POSE, (B, 6)))
    if name.startswith("WidowxReach-Random"):
        assert np.all(np.any(goal != first_goal, axis=-1))
    else:
        np.testing.assert_array_equal(goal, first_goal)
    state = step(state, uniform_actions(rng))
    np.testing.assert_array_equal(state.info["steps"], 1.0)
    np.testing.assert_array_equal(state.done, 0.0)


def test_compute_reward_batched():
    """HER's reward: any batch shape (..., 3) -> (...), jittable, for goal-only reward kinds."""
    rng = np.random.default_rng(5)
    achieved = rng.uniform(-0.2, 0.2, (2, 5, 3)).astype(np.float32)
    desired = achieved + rng.uniform(-0.03, 0.03, (2, 5, 3)).astype(np.float32)
    d = np.linalg.norm(achieved - desired, axis=-1)
    dense = mjx_reach.make("WidowxReach-Random-v0", obs="dict")
    r = jax.jit(dense.compute_reward)(achieved, desired)
    assert r.shape == (2, 5)
    np.testing.assert_allclose(r, -(d**2), atol=1e-7)
    sparse = mjx_reach.make("WidowxReach-Random-v0", obs="dict", reward="sparse")
    r = jax.vmap(sparse.compute_reward)(achieved[0], desired[0])
    np.testing.assert_array_equal(r, -(d[0] > sparse.config.sparse_threshold).astype(np.float32))
    both = mjx_reach.make(
        "WidowxReach-Random-v0", obs="dict", reward="distance_sparse", sparse_threshold=0.01
    )
    r = jax.jit(both.compute_reward)(achieved, desired)
    np.testing.assert_allclose(r, -d - (d > 0.01), atol=1e-6)
    bonus = mjx_reach.make(
        "WidowxReach-Random-v0", obs="dict", reward="distance_bonus", sparse_threshold=0.03
    )
    r = jax.jit(bonus.compute_reward)(achieved, desired)
    assert 0 < (d <= 0.03).sum() < d.size  # both sides of the threshold are checked
    np.testing.assert_allclose(r, -d + (d <= 0.03), atol=1e-6)
    cone = mjx_reach.make(
        "WidowxReach-Random-v0", obs="dict", reward="distance_cone", sparse_threshold=0.03
    )
    r = jax.jit(cone.compute_reward)(achieved, desired)
    np.testing.assert_allclose(r, -d + np.clip(1 - d / 0.03, 0, None), atol=1e-6)
    at_goal = jax.jit(cone.compute_reward)(desired[:, :1], desired[:, :1])
    np.testing.assert_allclose(at_goal, 1.0)  # the whole bonus at the goal itself
    with pytest.raises(ValueError, match="dense"):
        mjx_reach.make("WidowxReach-Random-v0", reward="progress").compute_reward(achieved, desired)


@pytest.mark.parametrize(
    "name,options,listed",
    [
        ("WidowxReach-Nope-v0", {}, ["WidowxReach-Fixed-v0", "WidowxReach-Random-v0"]),
        ("WidowxReach-Fixed-v0", {"speed": 1}, ["dynamics", "termination", "obs"]),
        ("WidowxReach-Fixed-v0", {"obs": "pixels"}, list(task.OBS_LAYOUTS)),
        ("WidowxReach-Fixed-v0", {"dynamics": "torque"}, list(task.DYNAMICS)),
        ("WidowxReach-Fixed-v0", {"reward": "huber"}, list(task.REWARDS)),
        ("WidowxReach-Fixed-v0", {"goal": "moving"}, list(task.GOALS)),
        ("WidowxReach-Fixed-v0", {"termination": "yes"}, ["True", "False"]),
    ],
)
def test_unknown_names_list_the_valid_ones(name, options, listed):
    with pytest.raises(ValueError) as error:
        mjx_reach.make(name, **options)
    for word in listed:
        assert word in str(error.value)


def _device_put_replicated(tree, devices):
    """Stand-in for ``jax.device_put_replicated`` (removed from JAX; Brax 0.14.2 still calls it)."""
    return jax.tree.map(lambda x: jnp.stack([jnp.asarray(x)] * len(devices)), tree)


@pytest.mark.slow
def test_brax_ppo_runs(monkeypatch):
    """``brax.training``'s PPO trains a few steps on the Brax view of the env."""
    from brax.training.agents.ppo import train as ppo

    if not hasattr(jax, "device_put_replicated"):
        monkeypatch.setattr(jax, "device_put_replicated", _device_put_replicated, raising=False)
    env = brax_env(mjx_reach.make("WidowxReach-Fixed-v0"))
    _, params, metrics = ppo.train(
        env,
        num_timesteps=160,
        episode_length=100,
        num_envs=8,
        batch_size=8,
        num_minibatches=1,
        unroll_length=10,
        num_updates_per_batch=1,
        num_evals=2,
        num_eval_envs=4,
        seed=0,
    )
    assert np.isfinite(metrics["eval/episode_reward"])
    assert all(np.all(np.isfinite(leaf)) for leaf in jax.tree.leaves(params))
