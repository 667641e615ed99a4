"""SAC, TD3, DDPG and their HER variants: loss numerics, export parity, short CPU learning."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest
from numerics import assert_forward_parity, forward_error_bound

from eval.rollout import stacked_rollouts
from hardware import observation
from hardware.policy import load_policy
from train.algos import trainer_class
from train.common import learning_rate, make_env, policy_input
from train.config import RunConfig, resolve
from train.export import export_policy
from train.networks import MLP
from train.offpolicy import OffPolicy, make_losses, polyak, squashed_gaussian
from train.platform import OFF_POLICY_CPU

ALGOS = ("sac", "td3", "ddpg", "sac_her", "td3_her")
ENV1, ENV2 = "WidowxReach-Fixed-v0", "WidowxReach-Random-v0"
HYPER = {
    "gamma": jnp.float32(0.9),
    "target_noise": jnp.float32(0.0),
    "noise_clip": jnp.float32(0.5),
}


@pytest.fixture(scope="module")
def envs():
    """One env per layout, shared by every test of the module."""
    return {
        "goal": make_env(ENV1, {"obs": "goal"}),
        **{obs: make_env(ENV2, {"obs": obs}) for obs in observation.DICT_LAYOUTS},
    }


def linear(key, n_in, n_out):
    k1, k2 = jax.random.split(key)
    return {
        "params": {
            "output": {
                "kernel": jax.random.normal(k1, (n_in, n_out)) * 0.5,
                "bias": jax.random.normal(k2, (n_out,)) * 0.1,
            }
        }
    }


def np_linear(p, x):
    return np.asarray(x) @ np.asarray(p["params"]["output"]["kernel"]) + np.asarray(
        p["params"]["output"]["bias"]
    )


def tiny_batch(key, obs_dim=3, act_dim=2, n=5):
    k = jax.random.split(key, 4)
    return {
        "obs": jax.random.normal(k[0], (n, obs_dim)),
        "next_obs": jax.random.normal(k[1], (n, obs_dim)),
        "action": jax.random.uniform(k[2], (n, act_dim), minval=-1, maxval=1),
        "reward": jax.random.normal(k[3], (n,)),
        "termination": jnp.array([0.0, 1.0, 0.0, 0.0, 1.0]),
    }


def test_squashed_gaussian_log_prob_matches_change_of_variables():
    mean, log_std = jnp.array([[0.3, -1.2]]), jnp.array([[-0.5, 0.2]])
    noise = jnp.array([[0.7, -1.1]])
    action, logp = squashed_gaussian(mean, log_std, noise)
    u = np.asarray(mean + np.exp(log_std) * noise)
    std = np.exp(np.asarray(log_std))
    gauss = -0.5 * ((u - np.asarray(mean)) / std) ** 2 - np.log(std) - 0.5 * np.log(2 * np.pi)
    expected = gauss.sum() - np.log(1 - np.tanh(u) ** 2).sum()
    np.testing.assert_allclose(action, np.tanh(u), rtol=1e-6)
    np.testing.assert_allclose(logp[0], expected, rtol=1e-5)


def test_td3_losses_by_hand():
    """Twin-critic target r + γ(1 - term)·min Q'(s', μ'(s')), 0.5·Σ MSE; actor −Q₁ + λ·Σu²."""
    keys = jax.random.split(jax.random.PRNGKey(0), 6)
    actor_net, critic_net = MLP((), 2, "relu"), MLP((), 1, "relu")
    losses = make_losses(actor_net, critic_net, act_dim=2, stochastic=False)
    target_actor = linear(keys[0], 3, 2)
    critic = jax.tree.map(lambda *x: jnp.stack(x), linear(keys[1], 5, 1), linear(keys[2], 5, 1))
    target = jax.tree.map(lambda *x: jnp.stack(x), linear(keys[3], 5, 1), linear(keys[4], 5, 1))
    batch = tiny_batch(keys[5])
    loss, _ = losses["critic"](critic, target, target_actor, None, batch, HYPER, keys[5])

    b = jax.device_get(batch)
    next_a = np.tanh(np_linear(target_actor, b["next_obs"]))
    sa_next = np.concatenate([b["next_obs"], next_a], -1)
    q_next = [np_linear(jax.tree.map(lambda x, i=i: x[i], target), sa_next)[:, 0] for i in (0, 1)]
    y = b["reward"] + 0.9 * (1 - b["termination"]) * np.minimum(*q_next)
    sa = np.concatenate([b["obs"], b["action"]], -1)
    q = [np_linear(jax.tree.map(lambda x, i=i: x[i], critic), sa)[:, 0] for i in (0, 1)]
    expected = 0.5 * sum(np.mean((qi - y) ** 2) for qi in q)
    np.testing.assert_allclose(loss, expected, rtol=1e-5)

    # actor: −Q₁(s, tanh(u)) plus the L2 cost λ·Σu² on the pre-tanh output u
    a_loss, info = losses["actor"](target_actor, critic, None, batch, {"action_l2": 0.3}, keys[0])
    u = np_linear(target_actor, b["obs"])
    q1 = np_linear(jax.tree.map(lambda x: x[0], critic), np.concatenate([b["obs"], np.tanh(u)], -1))
    np.testing.assert_allclose(a_loss, -q1.mean() + 0.3 * (u**2).sum(-1).mean(), rtol=1e-5)
    np.testing.assert_allclose(info["pre_tanh"], np.abs(u).mean(), rtol=1e-5)


def test_sac_losses_by_hand():
    """Soft target with −α·log π(a'|s'), actor loss α·log π − min Q, temperature gradient sign."""
    keys = jax.random.split(jax.random.PRNGKey(1), 6)
    actor_net, critic_net = MLP((), 4, "relu"), MLP((), 1, "relu")
    losses = make_losses(actor_net, critic_net, act_dim=2, stochastic=True)
    actor = linear(keys[0], 3, 4)
    critic = jax.tree.map(lambda *x: jnp.stack(x), linear(keys[1], 5, 1), linear(keys[2], 5, 1))
    batch, log_alpha = tiny_batch(keys[3]), jnp.log(jnp.float32(0.2))
    b = jax.device_get(batch)

    def np_policy(obs, key):
        out = np_linear(actor, obs)
        mean, log_std = out[:, :2], np.clip(out[:, 2:], -20, 2)
        u = mean + np.exp(log_std) * np.asarray(jax.random.normal(key, mean.shape))
        a, logp = squashed_gaussian(
            jnp.asarray(mean), jnp.asarray(log_std), (jnp.asarray(u) - mean) / np.exp(log_std)
        )
        return np.asarray(a), np.asarray(logp)

    def np_q(obs, a):
        sa = np.concatenate([obs, a], -1)
        return np.stack(
            [np_linear(jax.tree.map(lambda x, i=i: x[i], critic), sa)[:, 0] for i in (0, 1)]
        )

    loss, _ = losses["critic"](critic, critic, actor, log_alpha, batch, HYPER, keys[4])
    a2, logp2 = np_policy(b["next_obs"], keys[4])
    y = b["reward"] + 0.9 * (1 - b["termination"]) * (np_q(b["next_obs"], a2).min(0) - 0.2 * logp2)
    expected = 0.5 * ((np_q(b["obs"], b["action"]) - y) ** 2).mean(1).sum()
    np.testing.assert_allclose(loss, expected, rtol=1e-4)

    a_loss, info = losses["actor"](actor, critic, log_alpha, batch, {"action_l2": 0.0}, keys[5])
    a1, logp1 = np_policy(b["obs"], keys[5])
    np.testing.assert_allclose(a_loss, np.mean(0.2 * logp1 - np_q(b["obs"], a1).min(0)), rtol=1e-4)
    np.testing.assert_allclose(info["entropy"], -logp1.mean(), rtol=1e-5)

    grad = jax.grad(lambda la, h: losses["alpha"](la, h)[0])
    assert grad(log_alpha, jnp.float32(-3.0)) < 0  # entropy below target -2: alpha rises
    assert grad(log_alpha, jnp.float32(-1.0)) > 0  # above target: alpha falls


def test_polyak_average():
    out = polyak({"w": jnp.ones(3)}, {"w": jnp.zeros(3)}, 0.25)
    np.testing.assert_allclose(out["w"], 0.75)


@pytest.mark.parametrize("rho", [0.0, 0.9])
def test_exploration_noise_is_ar1_with_unit_variance_and_restarts_each_episode(rho):
    """Correlated exploration keeps a standard-normal marginal; ``rho`` is its lag-1 correlation
    within an episode, and an episode's first step is independent of the last one's noise."""
    envs, steps = 64, 2000
    done = jnp.zeros(envs).at[: envs // 2].set(1.0)  # half the envs restart every step

    def step(noise, key):
        nxt = OffPolicy._next_noise(noise, done, key, jnp.float32(rho))
        return nxt, (noise, nxt)

    keys = jax.random.split(jax.random.PRNGKey(0), steps)
    _, (before, after) = jax.lax.scan(step, jnp.zeros((envs, 3)), keys)
    before, after = np.asarray(before[100:]), np.asarray(after[100:])  # past the zero start

    def corr(a, b):
        return np.corrcoef(a.ravel(), b.ravel())[0, 1]

    walking, restarting = slice(envs // 2, None), slice(None, envs // 2)
    assert abs(after[:, walking].std() - 1.0) < 0.05
    assert abs(corr(before[:, walking], after[:, walking]) - rho) < 0.03
    assert abs(after[:, restarting].std() - 1.0) < 0.05
    assert abs(corr(before[:, restarting], after[:, restarting])) < 0.03


def test_every_algorithm_resolves_its_bundled_yaml():
    for algo in ALGOS:
        for env in ("WidowxReach-Fixed-v0", "WidowxReach-Random-v0"):
            cls = trainer_class(algo)
            obs = "dict" if algo.endswith("_her") else "goal"
            run, cfg = resolve(cls.Config, RunConfig(algo=algo, env=env), [{"obs": obs}], env, obs)
            assert isinstance(cfg, cls.Config) and run.total_steps > 0
            assert cfg.grad_steps % cfg.policy_delay == 0


def test_her_refuses_a_flat_observation(envs):
    with pytest.raises(ValueError, match="obs='dict' or 'dict_base'"):
        trainer_class("sac_her")(envs["goal"], trainer_class("sac_her").Config(num_envs=4))


def test_her_stores_the_envs_penalty_with_each_transition():
    """With ``workspace_penalty`` the buffer holds each step's penalty (what HER keeps beside
    the relabelled goal reward): stored reward = the goals' reward − penalty, and moves pushed
    into the workspace walls are charged. Without it, or without HER, nothing extra is stored."""
    cls = trainer_class("td3_her")
    cfg = cls.Config(num_envs=8, collect_steps=60, buffer_size=600, hidden=(16, 16))
    nominal = cls(make_env(ENV2, {"obs": "dict"}), cfg)
    assert "penalty" not in jax.jit(nominal.init)(jax.random.PRNGKey(0), cfg.hyper()).buffer.data
    env = make_env(ENV2, {"obs": "dict", "workspace_penalty": 10.0})
    plain = trainer_class("td3")(make_env(ENV2, {"workspace_penalty": 10.0}), cfg)
    assert "penalty" not in jax.jit(plain.init)(jax.random.PRNGKey(0), cfg.hyper()).buffer.data
    trainer = cls(env, cfg)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), cfg.hyper())
    state, _ = jax.jit(trainer._collect)(state, cfg.hyper())
    data = jax.device_get(state.buffer.data)
    goal_reward = env.compute_reward(data["next_obs"]["achieved_goal"], data["obs"]["desired_goal"])
    np.testing.assert_allclose(data["reward"], np.asarray(goal_reward) - data["penalty"], atol=1e-6)
    assert (data["penalty"] >= 0).all()
    step = jax.jit(jax.vmap(trainer.env.step))
    shoulder_forward = jnp.tile(jnp.asarray([0.0, 1, 0, 0, 0, 0]), (4, 1))
    env_state = jax.vmap(trainer.env.reset)(jax.random.split(jax.random.PRNGKey(1), 4))
    for _ in range(40):  # into the workspace wall
        before, env_state = env_state, step(env_state, shoulder_forward)
    charged = trainer._transition(before, shoulder_forward, env_state)["penalty"]
    assert (np.asarray(charged) > 0).all()


@pytest.mark.parametrize("goal_stats", [False, True])
def test_her_goal_stats_count_the_hindsight_goals(goal_stats):
    """On the fixed goal the env's desired goal has no spread. Alone (the default) its statistics
    collapse: a relabelled goal normalises to the clip. With ``her_goal_stats`` they pool the
    achieved goals at weight ``her_k``, so a relabelled goal stays well inside it."""
    env = make_env(ENV1, {"obs": "dict"})
    cls = trainer_class("td3_her")
    cfg = cls.Config(num_envs=4, buffer_size=400, hidden=(16, 16), her_goal_stats=goal_stats)
    trainer = cls(env, cfg)
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), cfg.hyper())
    k_real, k_moved = jax.random.split(jax.random.PRNGKey(1))
    real = jax.vmap(env.reset)(jax.random.split(k_real, 5))
    moved = jax.vmap(env.reset)(jax.random.split(k_moved, 5))
    moved = jax.vmap(lambda s: env.step(s, jnp.ones(env.action_size)))(moved)  # another ee
    obs = jax.tree.map(lambda a, b: jnp.stack([a, b]), real.obs, moved.obs)  # (T=2, N=5)
    stats = trainer._update_stats(state.obs_stats, obs)
    flat = policy_input(env, obs).reshape(-1, trainer.obs_dim)
    achieved, goal = slice(0, 3), slice(3, 6)
    goals = flat[:, goal]
    np.testing.assert_allclose(goals, goals[:1].repeat(len(goals), 0))  # one fixed goal
    relabelled = flat.at[:, goal].set(flat[:, achieved])
    normed = np.asarray(stats.normalize(relabelled)[:, goal])
    if not goal_stats:
        assert np.abs(normed).max() == pytest.approx(10.0)  # the clip
        return
    n, k, prior = len(flat), cfg.her_k, float(state.obs_stats.count)  # prior: mean 0, var 1
    pooled = np.concatenate([goals, flat[:, achieved]])
    weights = np.concatenate([np.ones(n), np.full(n, k)])
    total = prior + weights.sum()
    mean = (weights[:, None] * pooled).sum(0) / total
    var = (prior * (1.0 + mean**2) + (weights[:, None] * (pooled - mean) ** 2).sum(0)) / total
    np.testing.assert_allclose(stats.mean[goal], mean, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(stats.var[goal], var, rtol=1e-3, atol=1e-7)
    assert np.abs(normed).max() < 3.0
    # the other members keep the env's own statistics
    np.testing.assert_allclose(stats.mean[achieved], flat[:, achieved].mean(0), rtol=1e-4)


def test_a_linear_learning_rate_reaches_zero_at_the_runs_last_update(envs):
    """``lr_schedule: linear`` spans the updates a run applies (none before ``learning_starts``):
    after a 40-step budget each optimiser (SAC's actor, critics and temperature) has taken
    exactly its schedule's length in steps, the last at the smallest positive rate."""
    cls = trainer_class("sac")
    cfg = cls.Config(
        num_envs=4,
        collect_steps=1,
        grad_steps=2,
        policy_delay=2,
        iterations_per_chunk=10,
        buffer_size=400,
        batch_size=8,
        learning_starts=10,  # iterations 1-2 (4 and 8 steps) warm up, 3-10 update
        hidden=(8, 8),
        lr_schedule="linear",
    ).with_budget(40)
    trainer = cls(envs["goal"], cfg)
    hyper = cfg.hyper()
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), hyper)
    state, _ = jax.jit(trainer.chunk)(state, hyper)
    critic_updates, actor_updates = trainer.run_updates()
    assert (critic_updates, actor_updates) == (16, 8)
    for opt_state, updates, lr in (
        (state.actor_opt, actor_updates, hyper["actor_lr"]),
        (state.critic_opt, critic_updates, hyper["critic_lr"]),
        (state.alpha_opt, actor_updates, hyper["alpha_lr"]),
    ):
        adam, schedule = opt_state
        assert int(adam.count) == int(schedule.count) == updates
        rate = learning_rate(lr, "linear", updates)
        assert float(rate(updates - 1)) == pytest.approx(float(lr) / updates)
        assert float(rate(updates)) == 0.0


def test_the_constant_schedule_keeps_the_plain_adam_state(envs):
    """The default (SB2/SB3's rule) builds the optimiser the study cells always had."""
    cls = trainer_class("td3")
    cfg = cls.Config(num_envs=4, buffer_size=400, hidden=(8, 8)).with_budget(40)
    state = jax.jit(cls(envs["goal"], cfg).init)(jax.random.PRNGKey(0), cfg.hyper())
    plain = optax.adam(1e-3).init(state.actor)
    assert jax.tree.structure(state.actor_opt) == jax.tree.structure(plain)


@pytest.mark.parametrize("algo", ["ddpg", "sac"])
def test_one_gradient_step_writes_the_buffer_in_place(envs, algo):
    """At one gradient step an iteration must not copy a buffer field: with the update loop
    known to run once, XLA fused the collection's buffer write into the batch draws and
    copied a whole field at every iteration (5x slower at 500k transitions). The buffer's 777
    rows make its arrays' shapes unique in the compiled chunk; the copies outside the loop
    (the chunk's entry, where the caller keeps its state) are not per iteration."""
    cls = trainer_class(algo)
    rows = 777
    cfg = cls.Config(
        num_envs=4,
        collect_steps=1,
        grad_steps=1,
        iterations_per_chunk=3,
        buffer_size=4 * rows,
        batch_size=8,
        learning_starts=0,
        hidden=(8, 8),
    )
    trainer = cls(envs["goal"], cfg)
    hyper = jax.tree.map(lambda x: x[None], cfg.hyper())
    state = jax.vmap(trainer.init)(jax.random.PRNGKey(0)[None], hyper)
    hlo = jax.jit(jax.vmap(trainer.chunk)).lower(state, hyper).compile().as_text()
    body, in_loop = hlo.split("\nENTRY ")[0], []
    for line in body.splitlines():
        if " copy(" in line and f",{rows}," in line.replace("[", ",").replace("]", ","):
            in_loop.append(line.strip()[:120])
    assert not in_loop, in_loop


def test_her_dict_base_turns_each_relabelled_goal_into_the_base_frame_of_its_step(envs):
    """With ``dict_base`` HER relabels and rewards in the world frame, then the networks read
    the relabelled goal turned by the sampled step's own θ1: the batch is ``goal_base`` of the
    relabelled dict, and the turned offset keeps the distance the sparse reward was scored on."""
    env = envs["dict_base"]
    cls = trainer_class("td3_her")
    cfg = cls.Config(
        num_envs=4, buffer_size=800, hidden=(16, 16), iterations_per_chunk=60, normalize_obs=False
    )
    cfg = cls.Config(**{**cfg.to_dict(), "learning_starts": 10_000})  # collect only
    trainer = cls(env, cfg)
    state, _ = jax.jit(trainer.chunk)(
        jax.jit(trainer.init)(jax.random.PRNGKey(0), cfg.hyper()), cfg.hyper()
    )
    key = jax.random.PRNGKey(3)
    batch = trainer._sample(state, key, cfg.hyper())
    relabelled = trainer._stored_batch(state, key)
    moved = np.asarray(relabelled["relabelled"]) > 0
    assert 0.6 < moved.mean() < 0.95  # her_k 4: 80 % relabelled
    raw = jax.tree.map(np.asarray, relabelled["obs"])
    x = np.asarray(batch["obs"])
    np.testing.assert_allclose(x, np.asarray(observation.policy_input("dict_base", raw)), atol=1e-6)
    goal, ee, theta1 = raw["desired_goal"], raw["achieved_goal"], raw["observation"][:, 3]
    c, s = np.cos(theta1), np.sin(theta1)
    turned = np.stack(
        [c * goal[:, 0] + s * goal[:, 1], c * goal[:, 1] - s * goal[:, 0], goal[:, 2]], 1
    )
    np.testing.assert_allclose(x[:, 9:12], turned, atol=1e-6)
    np.testing.assert_allclose(
        np.linalg.norm(x[:, 12:15], axis=1), np.linalg.norm(ee - goal, axis=1), atol=1e-6
    )


@pytest.mark.parametrize(
    ("algo", "obs"),
    [("sac", "goal"), ("td3", "goal"), ("sac_her", "dict"), ("td3_her", "dict_base")],
)
def test_export_parity(envs, tmp_path, algo, obs):
    """The NumPy shim's actions equal ``trainer.act`` to 1e-5 on 1000 random observations, a
    dict layout's read by the file's own ``policy_input``."""
    env = envs[obs]
    cls = trainer_class(algo)
    trainer = cls(env, cls.Config(num_envs=4, buffer_size=400, hidden=(32, 32)))
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), trainer.cfg.hyper())
    k1, k2, k3 = jax.random.split(jax.random.PRNGKey(1), 3)
    dim = trainer.obs_dim
    stats = state.obs_stats.replace(
        mean=jax.random.normal(k1, (dim,)) * 0.1,
        var=jax.random.uniform(k2, (dim,), minval=0.01, maxval=0.5),
    )
    state = state.replace(obs_stats=stats)
    path = export_policy(
        tmp_path / "policy.npz",
        trainer.export(state),
        algorithm=algo,
        seed=0,
        env_name=env.name,
        env_kwargs={"obs": obs},
    )
    policy = load_policy(path, env=env.name, obs_layout=obs)
    flat = jax.random.normal(k3, (1000, dim)) * 0.3
    if obs in observation.DICT_LAYOUTS:
        raw = {
            "achieved_goal": flat[:, :3],
            "desired_goal": flat[:, 3:6],
            "observation": flat[:, 6:],
        }
    else:
        raw = flat
    if obs == "dict":  # sorted-key order: achieved_goal, desired_goal, observation
        np.testing.assert_array_equal(policy_input(env, raw), flat)
    expected = np.asarray(jax.jit(trainer.act)(state, raw))
    raw = jax.tree.map(np.asarray, raw)
    assert_forward_parity(expected, policy.act(raw), forward_error_bound(policy, raw))
    assert np.abs(expected).max() > 0.01  # a non-trivial policy


DETERMINISTIC = {"exploration_noise": 0.3, "action_l2": 0.01}  # TD3/DDPG(+HER) bundled values
ENTROPY = {"alpha_lr": 1e-3, "init_alpha": 0.05}  # SAC(+HER) bundled values
LEARN = {
    # algo: (env, obs layout, config overrides, iterations, metric, threshold)
    "sac": (ENV1, "goal", ENTROPY, 500, "success_50mm", 0.9),
    "td3": (ENV2, "goal", DETERMINISTIC, 1500, "success_50mm", 0.6),
    "ddpg": (ENV1, "goal", DETERMINISTIC, 1000, "success_50mm", 0.9),
    "sac_her": (ENV2, "dict", ENTROPY, 1500, "success_50mm", 0.5),
    "td3_her": (ENV2, "dict", DETERMINISTIC, 1500, "success_50mm", 0.5),
}
SMALL = dict(**OFF_POLICY_CPU, gamma=0.95, reward_scale=10.0, actor_lr=1e-3, critic_lr=1e-3)


@pytest.mark.slow
@pytest.mark.parametrize("algo", ALGOS)
def test_short_cpu_run_learns_to_reach(algo):
    """A few thousand env steps on 2 CPU cores lift deterministic success from (near) zero.

    Training uses the bundled reward (−d); success is scored on the same episodes either way.
    """
    env_name, obs, overrides, iterations, metric, threshold = LEARN[algo]
    env = make_env(env_name, {"obs": obs, "reward": "distance"})
    cls = trainer_class(algo)
    cfg = cls.Config(**{**SMALL, "iterations_per_chunk": iterations, **overrides})
    trainer = cls(env, cfg)
    hyper = cfg.hyper()
    state = jax.jit(trainer.init)(jax.random.PRNGKey(0), hyper)

    def success(state):
        one = jax.tree.map(lambda x: x[None], state)  # a stack of one policy
        return stacked_rollouts(env.env, trainer.act, one, 64, seed=7).metrics()[0][metric]

    before = success(state)
    state, metrics = jax.jit(trainer.chunk)(state, hyper)
    after = success(state)
    assert np.isfinite(float(metrics["critic_loss"]))
    assert after >= threshold and after > before + 0.3, (before, after)
