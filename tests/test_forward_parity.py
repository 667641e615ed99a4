"""The live network and the exported file act alike, and one table names the activations.

Training's final evaluation (``summary.json``), ``mjx-reach eval`` and the robot score the policy
file; the study's and ``tune``'s evaluations score the live network (``trainer.act``: tuning
evaluates states mid-training, and the study's numbers must stay bit for bit). So for every JAX
algorithm, after a few chunks of tiny training, ``trainer.act``, the file's JAX forward pass
(``mjx_reach.episodes.jax_policy``) and its NumPy one (``hardware.policy.Policy.act``) must give
the same deterministic actions to 1e-6 on observations the env produces, normalisation included.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjx_reach
from hardware.policy import ACTIVATIONS, PolicyFileError, activation, load_policy, squash
from mjx_reach.activations import jax_activation, jax_squash
from mjx_reach.episodes import jax_policy
from train import algos, loop
from train.common import make_env
from train.export import export_policy
from train.networks import MLP, mlp_layers

ENV1, ENV2 = "WidowxReach-Fixed-v0", "WidowxReach-Random-v0"
ON_POLICY = dict(num_envs=8, rollout_len=8, updates_per_chunk=2, hidden=(16, 16))
OFF_POLICY = dict(
    num_envs=8,
    iterations_per_chunk=8,
    batch_size=32,
    buffer_size=1024,
    learning_starts=32,
    hidden=(16, 16),
)
CASES = {
    # algo: (env, obs layout, config)
    "ppo": (ENV1, "paper", dict(ON_POLICY, minibatches=2, epochs=2)),
    "a2c": (ENV1, "paper", ON_POLICY),
    "trpo": (ENV1, "paper", dict(ON_POLICY, vf_minibatches=2, vf_epochs=2)),
    "acktr": (ENV1, "paper", dict(ON_POLICY, inverse_every=2)),
    "sac": (ENV2, "goal", OFF_POLICY),
    "td3": (ENV2, "goal", OFF_POLICY),
    "ddpg": (ENV1, "goal", OFF_POLICY),
    "sac_her": (ENV2, "dict", OFF_POLICY),
    "td3_her": (ENV2, "dict", OFF_POLICY),
}
CHUNKS = 3
TOLERANCE = 1e-6


def env_observations(env_name: str, obs: str, envs: int = 64, steps: int = 4):
    """Raw observations the env produces: resets and a few uniform-random steps of ``envs``
    episodes, stacked (``steps + 1`` × ``envs`` rows; a dict layout stays a dict)."""
    env = mjx_reach.make(env_name, obs=obs)
    key = jax.random.PRNGKey(3)
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(key, envs))
    step = jax.jit(jax.vmap(env.step))
    rows = [state.obs]
    for t in range(steps):
        action = jax.random.uniform(jax.random.fold_in(key, t), (envs, env.action_size), minval=-1)
        state = step(state, action)
        rows.append(state.obs)
    return jax.tree.map(lambda *xs: jnp.concatenate(xs), *rows)


def trained(algo: str):
    """``(trainer, state, initial state)`` of one seed after ``CHUNKS`` chunks of ``loop.train``."""
    env_name, obs, settings = CASES[algo]
    cls = algos.get(algo).load()
    cfg = cls.Config(**settings)
    if algos.get(algo).family == algos.JAX_ONPOLICY:
        cfg = cfg.with_budget(CHUNKS * cfg.num_envs * cfg.rollout_len * cfg.updates_per_chunk)
    trainer = cls(make_env(env_name, {"obs": obs}), cfg)
    hyper = jax.tree.map(lambda x: x[None], cfg.hyper())
    keys = jax.random.PRNGKey(0)[None]
    result = loop.train(trainer, hyper, keys, CHUNKS)
    state = jax.tree.map(lambda x: x[0], result.state)
    return trainer, state, jax.jit(trainer.init)(keys[0], cfg.hyper())


@pytest.mark.slow
@pytest.mark.parametrize("algo", list(CASES))
def test_live_network_and_exported_file_give_the_same_actions(tmp_path, algo):
    env_name, obs_layout, _ = CASES[algo]
    trainer, state, initial = trained(algo)
    policy = load_policy(
        export_policy(
            tmp_path / "policy.npz",
            trainer.export(state),
            algorithm=algo,
            seed=0,
            env_name=env_name,
            env_kwargs={"obs": obs_layout},
        ),
        env=env_name,
        obs_layout=obs_layout,
    )
    # trained, not at init, and with observation statistics the env moved
    init_kernel = trainer.export(initial).layers[-1][0]
    assert np.abs(policy.layers[-1][0] - init_kernel).max() > 1e-4
    assert policy.meta["obs_norm"]["enabled"]
    assert np.abs(policy.obs_mean).max() > 1e-2 and np.abs(policy.obs_var - 1.0).max() > 1e-2

    obs = env_observations(env_name, obs_layout)
    live = np.asarray(jax.jit(trainer.act)(state, obs), dtype=np.float64)
    params, act = jax_policy(policy)
    file_jax = np.asarray(jax.jit(act)(params, obs), dtype=np.float64)
    file_numpy = policy.act(jax.tree.map(np.asarray, obs))
    assert live.shape == file_numpy.shape == (5 * 64, 6)
    assert np.ptp(live, axis=0).min() > 1e-4  # actions that depend on the observation
    for name, actions in (("the file's JAX forward pass", file_jax), ("Policy.act", file_numpy)):
        gap = np.abs(actions - live).max()
        assert gap <= TOLERANCE, f"{algo}: trainer.act and {name} differ by {gap:.3g}"


@pytest.mark.parametrize("name", list(ACTIVATIONS))
def test_every_activation_of_the_table_builds_the_network_the_file_runs(tmp_path, name):
    """Training's ``MLP`` with any activation of the table, exported, runs the same forward pass
    in ``Policy.act``: the name means one function on both sides."""
    rng = np.random.default_rng(1)
    net = MLP(hidden=(16, 8), out=6, activation=name, output_scale=1.0)
    params = net.init(jax.random.PRNGKey(0), jnp.zeros((1, 9)))
    layers = [(np.asarray(k), np.asarray(b)) for k, b in mlp_layers(params)]
    policy = load_policy(
        export_policy(
            tmp_path / "p.npz",
            _export(layers, name),
            algorithm="ppo",
            seed=0,
            env_name=ENV1,
            env_kwargs={"obs": "paper"},
        )
    )
    x = rng.normal(size=(256, 9)).astype(np.float32)
    live = np.clip(np.asarray(net.apply(params, jnp.asarray(x)), np.float64), -1.0, 1.0)
    gap = np.abs(policy.act(x.astype(np.float64)) - live).max()
    assert gap <= TOLERANCE, f"{name}: MLP and Policy.act differ by {gap:.3g}"


def _export(layers, name: str):
    from train.common import PolicyExport

    return PolicyExport(layers, np.zeros(9), np.ones(9), False, name, "clip")


@pytest.mark.parametrize(
    ("lookup", "what"),
    [
        (activation, "activation"),
        (jax_activation, "activation"),
        (squash, "squash"),
        (jax_squash, "squash"),
    ],
)
def test_an_unknown_name_is_one_error_listing_the_table(lookup, what):
    with pytest.raises(PolicyFileError, match=rf"^unknown {what} 'gelu'; known: \w+(, \w+)+$"):
        lookup("gelu")


def test_the_network_refuses_an_unknown_activation():
    known = ", ".join(sorted(ACTIVATIONS))
    with pytest.raises(PolicyFileError, match=f"unknown activation 'gelu'; known: {known}"):
        MLP(hidden=(4,), out=2, activation="gelu").init(jax.random.PRNGKey(0), jnp.zeros((1, 9)))
