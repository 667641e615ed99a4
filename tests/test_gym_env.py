"""The Gymnasium env on MuJoCo C and PyBullet: API checkers, registration, HER compatibility and
trajectories cross-checked against the MJX env."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import mjx_reach  # noqa: E402  (registers the Gymnasium ids)
from hardware import observation, widowx  # noqa: E402
from hardware.kinematics import end_effector  # noqa: E402
from hardware.metrics import threshold_key  # noqa: E402
from mjx_reach import task  # noqa: E402
from mjx_reach.gym_env import BACKENDS, SUPPORTED_OPTIONS, make_env  # noqa: E402

IDS = [f"mjx_reach/{name}" for name in mjx_reach.ENVS]
RESET_EE = end_effector(task.RESET_POSE)


@pytest.fixture(params=BACKENDS)
def backend(request):
    if request.param == "pybullet":
        pytest.importorskip("pybullet")
    return request.param


def action_sequence(seed: int, steps: int = 100) -> np.ndarray:
    """Random actions, with a stretch pushing the shoulder forward into the workspace wall."""
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, 6)).astype(np.float32)
    actions[40:70] = [0, 1, 0, 0, 0, 0]
    return actions


def rollout(env, actions: np.ndarray, goal=None) -> dict[str, np.ndarray]:
    obs, _ = env.reset(seed=0, options=None if goal is None else {"goal": goal})
    out = {"obs": [], "reward": [], "rejected": []}
    for action in actions:
        obs, reward, *_, info = env.step(action)
        out["obs"].append(obs)
        out["reward"].append(reward)
        out["rejected"].append(info["rejected"])
    return {k: np.asarray(v) for k, v in out.items()}


@pytest.mark.parametrize("dynamics", task.DYNAMICS)
@pytest.mark.parametrize("obs", task.OBS_LAYOUTS)
def test_api_checkers_pass(backend, obs, dynamics):
    import stable_baselines3.common.env_checker as sb3_checker
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make(IDS[1], backend=backend, obs=obs, dynamics=dynamics)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
        sb3_checker.check_env(env.unwrapped)
    assert hasattr(env.unwrapped, "compute_reward") == (obs in observation.DICT_LAYOUTS)
    env.close()


def test_registration():
    for env_id in IDS:
        spec = gymnasium.spec(env_id)
        assert spec.max_episode_steps == 100
        assert set(spec.kwargs) == {"name", "backend", *mjx_reach.ReachConfig.option_names()}
        assert spec.kwargs["backend"] == "mujoco"
    env = gymnasium.make(IDS[0], termination=False)
    env.reset(seed=0)
    for t in range(1, 101):
        _, _, terminated, truncated, _ = env.step(np.zeros(6, np.float32))
        assert not terminated and truncated == (t == 100)
    env.close()


def test_errors_list_the_valid_choices():
    with pytest.raises(ValueError, match="mujoco.*pybullet"):
        make_env("WidowxReach-Fixed-v0", backend="isaac")
    with pytest.raises(ValueError, match="termination"):
        gymnasium.make(IDS[0], speed=2)
    with pytest.raises(ValueError, match="dense"):
        make_env("WidowxReach-Fixed-v0", obs="dict", reward="progress")
    defaults = mjx_reach.ReachConfig()
    switches = [  # the JAX env's on/off options beyond these backends' (randomisation, variants)
        n
        for n in defaults.option_names()
        if n not in SUPPORTED_OPTIONS
        if isinstance(getattr(defaults, n), bool)
    ]
    for name in switches:
        with pytest.raises(ValueError, match="JAX env"):
            make_env(
                "WidowxReach-Fixed-v0", dynamics="position", **{name: not getattr(defaults, name)}
            )


def test_package_imports_without_pybullet():
    """The GPU machine has no PyBullet: ``import mjx_reach`` (which registers the Gymnasium ids)
    must not need it."""
    code = (
        "import sys; sys.modules['pybullet'] = None\n"
        "import gymnasium, mjx_reach; mjx_reach.env_config('WidowxReach-Random-v0', obs='goal')\n"
        "assert 'mjx_reach/WidowxReach-Random-v0' in gymnasium.registry"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("termination", [True, False])
def test_info_and_early_termination(backend, termination):
    """A goal at the reset end effector is reached at once; ``info`` has every success flag."""
    env = make_env("WidowxReach-Fixed-v0", backend=backend, termination=termination)
    env.reset(seed=0, options={"goal": RESET_EE})
    _, reward, terminated, truncated, info = env.step(np.zeros(6, np.float32))
    assert terminated == termination and not truncated
    assert info["distance"] < widowx.EARLY_STOP_DISTANCE and reward > -1e-6
    expected = {
        "distance",
        "rejected",
        "is_success",
        *(f"success_{threshold_key(t)}" for t in task.THRESHOLDS),
    }
    assert set(info) == expected
    assert info["is_success"] == 1.0 and info["success_0.5mm"] == 1.0 and info["rejected"] == 0.0
    env.close()


def test_random_goals(backend):
    env = make_env("WidowxReach-Random-v0", backend=backend, obs="goal")
    goals = np.array([env.reset(seed=s)[0][9:12] for s in (0, 0, 1)])
    np.testing.assert_array_equal(goals[0], goals[1])
    assert np.any(goals[0] != goals[2])
    assert np.all((goals >= task.GOAL_LOW) & (goals <= task.GOAL_HIGH))
    env.close()


def test_compute_reward_batched(backend):
    """HerReplayBuffer's call: (n, 3) goal batches and a list of infos give (n,) rewards that
    equal the step rewards."""
    env = make_env("WidowxReach-Random-v0", backend=backend, obs="dict", reward="sparse")
    obs, _ = env.reset(seed=0)
    achieved, desired, rewards, infos = [], [], [], []
    for action in action_sequence(1, 8):
        obs, reward, *_, info = env.step(action)
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        rewards.append(reward)
        infos.append(info)
    batch = env.compute_reward(np.array(achieved), np.array(desired), np.array(infos))
    assert batch.shape == (8,)
    np.testing.assert_array_equal(batch, rewards)
    near = np.array(desired) + 0.01
    np.testing.assert_array_equal(env.compute_reward(near, np.array(desired), infos), 0.0)
    dense = make_env("WidowxReach-Random-v0", backend=backend, obs="dict")
    d = np.linalg.norm(np.array(achieved) - np.array(desired), axis=-1)
    np.testing.assert_allclose(
        dense.compute_reward(np.array(achieved), np.array(desired), infos), -(d**2), rtol=1e-6
    )
    env.close()
    dense.close()


@pytest.mark.slow
def test_her_replay_buffer_trains():
    """SB3's SAC with HerReplayBuffer runs on the dict layout (relabelling calls compute_reward)."""
    from stable_baselines3 import SAC, HerReplayBuffer

    env = gymnasium.make(IDS[1], obs="dict")
    model = SAC(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
        learning_starts=100,
        batch_size=32,
        policy_kwargs={"net_arch": [32, 32]},
        seed=0,
        device="cpu",
    )
    model.learn(300)
    buffer = model.replay_buffer
    assert buffer.size() == 300  # every env step stored (3 episodes of 100)
    batch = buffer.sample(256)
    goals = batch.observations["desired_goal"].numpy()
    assert len(np.unique(goals.round(6), axis=0)) > 3  # relabelled: not only the 3 episode goals
    reward = env.unwrapped.compute_reward(batch.next_observations["achieved_goal"].numpy(), goals)
    np.testing.assert_allclose(batch.rewards.numpy().ravel(), reward, rtol=1e-5, atol=1e-7)
    env.close()


def test_kinematic_trajectories_match_mjx(batched_env, backend):
    """The same actions from the reset pose give the same trajectory in MJX and on the CPU
    backend: joints, end effector (1e-4 m), rewards and rejections."""
    import jax

    _, reset, step = batched_env("WidowxReach-Fixed-v0", obs="paper", dynamics="kinematic")
    sequences = np.stack([action_sequence(seed) for seed in range(4)], axis=1)  # (T, 4, 6)
    state = reset(jax.random.split(jax.random.PRNGKey(0), 4))
    mjx_obs, mjx_reward, mjx_rejected = [], [], []
    for actions in sequences:
        state = step(state, actions)
        mjx_obs.append(np.asarray(state.obs))
        mjx_reward.append(np.asarray(state.reward))
        mjx_rejected.append(np.asarray(state.metrics["rejected"]))
    env = make_env("WidowxReach-Fixed-v0", backend=backend)
    for lane in range(4):
        cpu = rollout(env, sequences[:, lane])
        obs = np.stack(mjx_obs)[:, lane]
        np.testing.assert_allclose(cpu["obs"][:, :3], obs[:, :3], atol=1e-4)
        np.testing.assert_allclose(cpu["obs"][:, 3:], obs[:, 3:], atol=1e-6)
        np.testing.assert_allclose(cpu["reward"], np.stack(mjx_reward)[:, lane], atol=1e-5)
        np.testing.assert_array_equal(cpu["rejected"], np.stack(mjx_rejected)[:, lane])
        assert cpu["rejected"].sum() > 0
    env.close()


def test_workspace_penalty_charges_refused_moves_alike_in_mjx_and_gym(batched_env, backend):
    """``workspace_penalty`` takes w × (how far the refused proposal's end effector lies outside
    the box) from the reward, in MJX and on the CPU backend alike; the goal env's
    ``compute_reward`` takes the step's ``info['penalty']`` off again (SB3's HER relabelling),
    and an env without the option reports no penalty."""
    import jax

    w, options = 10.0, {"obs": "dict", "reward": "sparse", "sparse_threshold": 0.005}
    _, reset, step = batched_env("WidowxReach-Fixed-v0", workspace_penalty=w, **options)
    _, _, nominal_step = batched_env("WidowxReach-Fixed-v0", **options)
    actions = action_sequence(3)
    state = reset(jax.random.split(jax.random.PRNGKey(0), 1))
    assert "penalty" not in nominal_step(state, actions[:1]).metrics
    mjx_penalty, mjx_reward, expected = [], [], []
    for action in actions:
        before = np.asarray(state.info["target"])[0]
        state = step(state, action[None])
        mjx_penalty.append(float(state.metrics["penalty"][0]))
        mjx_reward.append(float(state.reward[0]))
        move = task.apply_action(before, action, end_effector, np)
        expected.append(w * move.overshoot)
    mjx_penalty = np.asarray(mjx_penalty)
    np.testing.assert_allclose(mjx_penalty, expected, atol=1e-4)
    assert (mjx_penalty > 0).sum() >= 5  # the stretch pushing into the wall is charged
    env = make_env("WidowxReach-Fixed-v0", backend=backend, workspace_penalty=w, **options)
    env.reset(seed=0)
    achieved, desired, rewards, infos = [], [], [], []
    for action in actions:
        obs, reward, *_, info = env.step(action)
        achieved.append(obs["achieved_goal"])
        desired.append(obs["desired_goal"])
        rewards.append(reward)
        infos.append(info)
    penalty = np.array([i["penalty"] for i in infos])
    np.testing.assert_allclose(penalty, mjx_penalty, atol=1e-4)
    np.testing.assert_allclose(rewards, mjx_reward, atol=1e-4)
    np.testing.assert_allclose(np.array(rewards), -1.0 - penalty, atol=1e-6)  # never within 5 mm
    relabelled = env.compute_reward(np.array(achieved), np.array(achieved), np.array(infos))
    np.testing.assert_allclose(relabelled, -penalty, atol=1e-6)  # goal reached, penalty kept
    env.close()


def test_position_step_tracked_within_100ms(backend):
    """From rest, a full-size step of every joint target is tracked to 1 mm of end-effector
    position by the end of one 100 ms control step."""
    env = make_env("WidowxReach-Fixed-v0", backend=backend, dynamics="position")
    for action in ([1, 1, 1, 1, 1, 1], [-1, -1, -1, -1, -1, -1], [1, -1, 1, -1, 1, 0]):
        action = np.asarray(action, np.float32)
        obs, _ = env.reset(seed=0)
        np.testing.assert_allclose(obs[:3], RESET_EE, atol=1e-6)
        obs, *_, info = env.step(action)
        target = task.apply_action(task.RESET_POSE, action, end_effector, np).proposal
        assert info["rejected"] == 0.0
        assert np.linalg.norm(obs[:3] - end_effector(target)) < 1e-3
    env.close()


@pytest.mark.slow
def test_position_trajectories_match_mjx(batched_env):
    """MuJoCo C and MJX integrate the same model with the same rate-limited set-points."""
    import jax

    _, reset, step = batched_env("WidowxReach-Fixed-v0", obs="paper", dynamics="position")
    sequences = np.stack([action_sequence(seed, 5) for seed in range(4)], axis=1)
    state = reset(jax.random.split(jax.random.PRNGKey(0), 4))
    mjx_obs = []
    for actions in sequences:
        state = step(state, actions)
        mjx_obs.append(np.asarray(state.obs))
    env = make_env("WidowxReach-Fixed-v0", dynamics="position")
    for lane in range(4):
        cpu = rollout(env, sequences[:, lane])
        np.testing.assert_allclose(cpu["obs"], np.stack(mjx_obs)[:, lane], atol=2e-5)
    env.close()


def test_position_mujoco_and_pybullet_agree():
    """The two CPU simulators track the same targets to within 1 mm (MuJoCo's position
    actuators sag a few tenths of a millimetre under gravity; PyBullet's motors do not)."""
    pytest.importorskip("pybullet")
    actions = action_sequence(2, 20)
    ee = {}
    for backend in BACKENDS:
        env = make_env("WidowxReach-Fixed-v0", backend=backend, dynamics="position")
        ee[backend] = rollout(env, actions)["obs"][:, :3]
        env.close()
    assert np.max(np.linalg.norm(ee["mujoco"] - ee["pybullet"], axis=-1)) < 1e-3


@pytest.mark.parametrize("layout", task.OBS_LAYOUTS)
def test_every_form_builds_and_sizes_a_layout_from_its_one_definition(layout):
    """The JAX env, the Gymnasium form and the robot PC's ``observation.build`` give the vector
    that ``hardware.observation.LAYOUTS`` lists for the reset pose, sized by its ``MEMBERS``."""
    import jax

    q, goal = task.RESET_POSE.astype(np.float64), np.asarray(task.FIXED_GOAL, np.float64)
    c, s = np.cos(q[0]), np.sin(q[0])
    to_base = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])  # world -> base turned by θ1
    values = {"end_effector": RESET_EE, "joints": q, "goal": goal, "offset": RESET_EE - goal}
    values |= {"base_goal": to_base @ goal, "base_offset": to_base @ (RESET_EE - goal)}
    spec = observation.LAYOUTS[layout]
    groups = spec if isinstance(spec, dict) else {"": spec}
    expected = {k: np.concatenate([values[m] for m in names]) for k, names in groups.items()}
    for key, names in groups.items():
        assert expected[key].size == sum(observation.MEMBERS[m] for m in names)

    jax_env = mjx_reach.make("WidowxReach-Fixed-v0", obs=layout)
    gym_env = make_env("WidowxReach-Fixed-v0", obs=layout)
    built = {
        "jax": jax_env.reset(jax.random.PRNGKey(0)).obs,
        "gym": gym_env.reset(seed=0)[0],
        "robot PC": observation.build(layout, q, goal),
    }
    for form, obs in built.items():
        got = obs if isinstance(obs, dict) else {"": obs}
        assert sorted(got) == sorted(expected), form
        for key in expected:
            np.testing.assert_allclose(np.asarray(got[key]), expected[key], atol=1e-5, err_msg=form)
    sizes = observation.member_sizes(layout)
    assert jax_env.observation_size == sizes
    shapes = (
        {k: v.shape[0] for k, v in gym_env.observation_space.items()}
        if isinstance(sizes, dict)
        else gym_env.observation_space.shape[0]
    )
    assert shapes == sizes
    assert observation.SIZES[layout] == sum(e.size for e in expected.values())
    assert gym_env.observation_space.contains(built["gym"])
    gym_env.close()
