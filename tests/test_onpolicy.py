"""The on-policy family (PPO, A2C, TRPO, ACKTR) on one core: tiny vmapped runs, export, learning."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numerics import assert_forward_parity, forward_error_bound

from hardware.policy import load_policy
from train.a2c import A2C
from train.acktr import ACKTR
from train.common import EPISODE_KEYS, make_env
from train.config import RunConfig
from train.export import export_policy
from train.onpolicy import bound_penalty
from train.ppo import PPO
from train.runner import train
from train.trpo import TRPO

TRAINERS = {"ppo": PPO, "a2c": A2C, "trpo": TRPO, "acktr": ACKTR}
TINY = dict(num_envs=8, rollout_len=8, updates_per_chunk=2, hidden=(16, 16))
TINY_EXTRA = {
    "ppo": dict(minibatches=2, epochs=2),
    "trpo": dict(vf_minibatches=2, vf_epochs=2),
    "acktr": dict(inverse_every=2),
}


def tiny(algo):
    env = make_env("WidowxReach-Fixed-v0", {"obs": "paper"})
    cls = TRAINERS[algo]
    cfg = cls.Config(**TINY, **TINY_EXTRA.get(algo, {})).with_budget(4 * 128)
    return env, cfg, cls(env, cfg)


def two_seeds(trainer, cfg, chunks=2):
    hyper = jax.tree.map(lambda x: jnp.stack([x, x]), cfg.hyper())
    state = jax.vmap(trainer.init)(jnp.stack([jax.random.PRNGKey(0), jax.random.PRNGKey(1)]), hyper)
    chunk = jax.jit(jax.vmap(trainer.chunk))
    for _ in range(chunks):
        state, metrics = chunk(state, hyper)
    return state, jax.device_get(metrics)


@pytest.mark.parametrize("algo", ["a2c", "trpo", "acktr"])
def test_seeds_train_apart_and_export_the_deterministic_actor(tmp_path, algo):
    env, cfg, trainer = tiny(algo)
    state, metrics = two_seeds(trainer, cfg)
    assert int(state.env_steps[0]) == 2 * trainer.steps_per_chunk
    assert all(np.all(np.isfinite(v)) for k, v in metrics.items() if k not in EPISODE_KEYS)
    assert not np.allclose(
        state.policy["params"]["output"]["kernel"][0], state.policy["params"]["output"]["kernel"][1]
    )
    seed_state = jax.tree.map(lambda x: x[1], state)
    env_args = dict(env_name="WidowxReach-Fixed-v0", env_kwargs={"obs": "paper"})
    exported = trainer.export(seed_state)
    path = export_policy(tmp_path / "p.npz", exported, algorithm=algo, seed=1, **env_args)
    policy = load_policy(path, env="WidowxReach-Fixed-v0", obs_layout="paper")
    obs = np.random.default_rng(0).uniform(-1.0, 1.0, size=(500, 9))
    expected = np.asarray(trainer.act(seed_state, jnp.asarray(obs, jnp.float32)))
    assert_forward_parity(expected, policy.act(obs), forward_error_bound(policy, obs))
    assert policy.meta["algorithm"] == algo


def test_acktr_steps_stay_inside_the_trust_region():
    """Each update's step is scaled so its predicted KL is at most ``max_kl`` (and shrunk when
    the measured KL is larger); the factors are running averages of symmetric PSD factors."""
    env, cfg, trainer = tiny("acktr")
    state, metrics = two_seeds(trainer, cfg, chunks=3)
    assert np.all(metrics["predicted_kl"] <= cfg.max_kl * (1 + 1e-4))
    assert np.all(metrics["step_size"] <= cfg.learning_rate)
    assert np.all((metrics["shrink"] > 0) & (metrics["shrink"] <= 1))  # measured-KL check
    for a, g in state.opt_state["factors"]["policy"]:
        a, g = np.asarray(a[0]), np.asarray(g[0])
        np.testing.assert_allclose(a, a.T, atol=1e-6)
        assert np.linalg.eigvalsh(a).min() > -1e-5 and np.linalg.eigvalsh(g).min() > -1e-9
        assert a[-1, -1] == pytest.approx(1.0)  # the bias input is always 1


@pytest.mark.slow
def test_acktr_refreshes_inverses_every_k_updates_in_a_branch_under_the_seeds_vmap():
    """The refresh is a ``lax.cond`` on the update's place in its chunk, the same for every seed,
    so vmap keeps the branch (no inverses computed and discarded every update), and the
    schedule holds: with ``inverse_every`` 2 the inverses after updates 0 and 1 are update 0's."""
    env = make_env("WidowxReach-Fixed-v0", {"obs": "paper"})

    def after_one_chunk(updates_per_chunk, inverse_every):
        extra = dict(TINY, updates_per_chunk=updates_per_chunk, inverse_every=inverse_every)
        cfg = ACKTR.Config(**extra).with_budget(4 * 128)
        trainer = ACKTR(env, cfg)
        hyper = jax.tree.map(lambda x: jnp.stack([x, x]), cfg.hyper())
        keys = jnp.stack([jax.random.PRNGKey(0), jax.random.PRNGKey(1)])
        state = jax.vmap(trainer.init)(keys, hyper)
        jaxpr = str(jax.make_jaxpr(jax.vmap(trainer.chunk))(state, hyper))
        assert jaxpr.count(" cond[") == 1
        state, _ = jax.jit(jax.vmap(trainer.chunk))(state, hyper)
        return jax.tree.leaves(state.opt_state["inverses"])

    first = after_one_chunk(1, 1)  # update 0's inverses
    for a, b in zip(after_one_chunk(2, 2), first, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)
    refreshed = after_one_chunk(2, 1)
    assert any(not np.allclose(a, b, atol=1e-6) for a, b in zip(refreshed, first, strict=True))


LEARN = {
    "a2c": dict(init_log_std=-1.0, gamma=0.95, learning_rate=1.5e-3, updates_per_chunk=100),
    "trpo": dict(init_log_std=-1.0),
    "acktr": dict(max_kl=0.003),
}


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["a2c", "trpo", "acktr"])
def test_learns_fixed_goal(tmp_path, algo):
    """Env1 at CPU scale (16 envs and reward -d as bundled, 200k steps, about a minute on
    two loaded cores): deterministic SR@50 >= 0.9."""
    run = RunConfig(
        algo=algo,
        env="WidowxReach-Fixed-v0",
        obs="paper",
        total_steps=200_000,
        env_options={"reward": "distance"},
        run="learn",
        runs_dir=str(tmp_path),
        eval_episodes=20,
    )
    cfg = TRAINERS[algo].Config(num_envs=16, **LEARN[algo])
    summary = train(run, cfg, quiet=True)
    assert summary["eval_mean"]["success_50mm"] >= 0.9


def test_bound_penalty_is_the_squared_excess_beyond_the_action_bounds():
    mean = jnp.array([[2.0, -0.5, 1.0], [-3.0, 0.0, 0.9]])
    assert float(bound_penalty(mean)) == pytest.approx((1.0 + 4.0) / 2)
    assert float(bound_penalty(jnp.clip(mean, -1, 1))) == 0.0


@pytest.mark.parametrize("algo", sorted(TRAINERS))
def test_bound_coef_brings_a_mean_far_beyond_the_bounds_back(algo):
    """A mean at 4 has every sample clipped to 1 by the env: the policy gradient alone leaves it
    there (drift within noise); ``bound_coef`` pulls it toward the bound in every trainer."""
    env = make_env("WidowxReach-Fixed-v0", {"obs": "paper"})
    faster = {"ppo": {"learning_rate": 0.01}, "a2c": {"learning_rate": 0.01}}
    faster["acktr"] = {"max_kl": 0.01}
    obs = jax.random.uniform(jax.random.PRNGKey(1), (256, 9), minval=-1, maxval=1)
    moved = {}
    for coef in (0.0, 1.0):
        cls = TRAINERS[algo]
        extra = {**TINY_EXTRA.get(algo, {}), **faster.get(algo, {})}
        cfg = cls.Config(**TINY, **extra, bound_coef=coef).with_budget(10**6)
        trainer, hyper = cls(env, cfg), cfg.hyper()
        state = trainer.init(jax.random.PRNGKey(0), hyper)
        params = state.policy["params"]
        output = {**params["output"], "bias": params["output"]["bias"].at[0].set(4.0)}
        state = state.replace(policy={"params": {**params, "output": output}})
        update = jax.jit(lambda s, trainer=trainer, hyper=hyper: trainer._update(s, hyper, 0))
        for _ in range(16):
            state, metrics = update(state)
        # the net on inputs in its normalised scale (raw ones would weigh the obs statistics)
        moved[coef] = 4.0 - float(trainer.policy_net.apply(state.policy, obs)[:, 0].mean())
        assert ("bound_penalty" in metrics) == (coef > 0 and algo != "trpo")
    assert abs(moved[0.0]) < 0.15 and moved[1.0] > 0.3


def test_a2c_max_kl_shrinks_the_policy_step_into_the_trust_region_and_not_the_value_step():
    """At a learning rate whose plain step moves the policy far (KL > 10 × max_kl on the
    batch), the applied step's measured KL is within max_kl to its quadratic model's error, and
    the value net takes the same step as without the trust region."""
    env = make_env("WidowxReach-Fixed-v0", {"obs": "paper"})
    max_kl = 1e-4
    learnt = {}
    for bound in (0.0, max_kl):
        cfg = A2C.Config(**TINY, learning_rate=0.05, max_kl=bound).with_budget(10**6)
        trainer, hyper = A2C(env, cfg), cfg.hyper()

        @jax.jit
        def one_update(key, trainer=trainer, hyper=hyper):
            state = trainer.init(key, hyper)
            *_, batch = trainer._collect(state, hyper)
            params = (state.policy, state.value, state.log_std)
            new, _, metrics = trainer.learn(params, state.opt_state, batch, hyper, key, 0, 0)
            return new, trainer.policy_kl(params, new, batch), metrics

        new, kl, metrics = one_update(jax.random.PRNGKey(0))
        learnt[bound] = new, float(kl), metrics
    (plain, plain_kl, _), (bounded, bounded_kl, metrics) = learnt[0.0], learnt[max_kl]
    assert plain_kl > 10 * max_kl and float(metrics["kl"]) == pytest.approx(plain_kl, rel=1e-4)
    assert 0 < float(metrics["shrink"]) < 0.5
    assert 0.2 * max_kl < bounded_kl <= 1.5 * max_kl
    for a, b in zip(jax.tree.leaves(plain[1]), jax.tree.leaves(bounded[1]), strict=True):
        np.testing.assert_array_equal(a, b)
