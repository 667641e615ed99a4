"""``hardware.rules`` gives the same numbers under NumPy (robot PC) and JAX (the jitted env)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from hardware import rules, widowx
from hardware.config import RobotConfig
from hardware.kinematics import end_effector
from hardware.ticks import TickMap
from mjx_reach import task
from mjx_reach.model import chain

BOUNDS = np.asarray(widowx.ACTION_BOUNDS)
LOW, HIGH = np.asarray(widowx.TARGET_LOW), np.asarray(widowx.TARGET_HIGH)
WS_LOW, WS_HIGH = np.asarray(widowx.WORKSPACE_LOW), np.asarray(widowx.WORKSPACE_HIGH)


def random_moves(seed: int, n: int):
    """Targets around the limits and actions beyond [-1, 1], both sides of the workspace faces."""
    rng = np.random.default_rng(seed)
    targets = rng.uniform(LOW - 0.1, HIGH + 0.1, (n, 6))
    return targets, rng.uniform(-3, 3, (n, 6))


def test_apply_action_numpy_and_jax_agree():
    targets, actions = random_moves(0, 2000)
    fk = chain().end_effector
    for scale in (1.0, 0.5):
        np_move = rules.apply_action(targets, actions, task.LIMITS, end_effector, scale, np)
        jax_fn = jax.jit(jax.vmap(lambda t, a, s=scale: task.apply_action(t, a, fk, jnp, s)))
        jax_move = jax_fn(jnp.asarray(targets, jnp.float32), jnp.asarray(actions, jnp.float32))
        np.testing.assert_allclose(jax_move.proposal, np_move.proposal, atol=1e-6)
        clipped = np.clip(targets, LOW, HIGH)
        assert np.all(np.abs(np_move.proposal - clipped) <= BOUNDS * scale + 1e-6)
        assert np.all((np_move.proposal >= LOW - 1e-6) & (np_move.proposal <= HIGH + 1e-6))
        ee = end_effector(np_move.proposal)
        clear = np.min(np.abs(np.concatenate([ee - WS_LOW, WS_HIGH - ee], -1)), -1) > 1e-5
        np.testing.assert_array_equal(np.asarray(jax_move.accepted)[clear], np_move.accepted[clear])
        assert 0.1 < np_move.accepted.mean() < 0.9  # moves both kept and refused
        refused = ~np_move.accepted
        np.testing.assert_array_equal(np_move.target[refused], targets[refused])
        np.testing.assert_array_equal(np_move.target[~refused], np_move.proposal[~refused])
        # overshoot: the distance from the proposal's end effector to the box, 0 inside it
        nearest = np.maximum(np.minimum(ee, WS_HIGH), WS_LOW)
        np.testing.assert_allclose(
            np_move.overshoot, np.linalg.norm(ee - nearest, axis=-1), atol=1e-7
        )
        assert np.all(np_move.overshoot[~refused] == 0) and np.all(np_move.overshoot[refused] > 0)
        np.testing.assert_allclose(jax_move.overshoot, np_move.overshoot, atol=1e-6)


def test_in_box_numpy_and_jax_agree():
    rng = np.random.default_rng(1)
    points = rng.uniform(WS_LOW - 0.05, WS_HIGH + 0.05, (5000, 3))
    expected = rules.in_box(points, WS_LOW, WS_HIGH, np)
    got = np.asarray(jax.jit(lambda p: rules.in_box(p, WS_LOW, WS_HIGH, jnp))(points))
    np.testing.assert_array_equal(got, expected)
    assert 0.2 < expected.mean() < 0.9  # both sides of the faces were drawn


def test_tick_grid_is_the_envs_and_the_drivers():
    base, size = rules.tick_grid()
    np.testing.assert_allclose(task.TICK_BASE, base, rtol=1e-6)
    np.testing.assert_allclose(task.TICK_SIZE, size, rtol=1e-6)
    tm = TickMap(RobotConfig())
    np.testing.assert_allclose(tm.resolution, size, rtol=1e-12)
    rng = np.random.default_rng(2)
    q = rng.uniform(LOW + 0.01, HIGH - 0.01, (3000, 6))
    np_q = rules.quantize(q, base, size, np)
    np.testing.assert_allclose(tm.quantize(q), np_q, atol=1e-9)  # what the servos are sent
    # the env runs in float32: the same float32 inputs give the same grid points
    q32, base32, size32 = (np.asarray(x, np.float32) for x in (q, base, size))
    jax_q = np.asarray(jax.jit(lambda x: rules.quantize(x, base32, size32, jnp))(q32))
    np.testing.assert_allclose(jax_q, rules.quantize(q32, base32, size32, np), atol=1e-6)
    assert np.all(np.abs(np_q - q) <= size / 2 + 1e-12)


def test_the_jax_env_the_gym_env_and_safety_apply_the_one_rule(monkeypatch):
    """From the same targets and actions the three callers send the same targets and refuse
    the same moves, each through ``rules.apply_action`` (counted as it is called)."""
    import mjx_reach
    from hardware.safety import Safety
    from mjx_reach.gym_env import make_env

    calls = []
    original = rules.apply_action

    def counted(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(rules, "apply_action", counted)
    rng = np.random.default_rng(3)
    starts = rng.uniform(LOW, HIGH, (4000, 6))
    starts = starts[rules.in_box(end_effector(starts), WS_LOW, WS_HIGH)][:64]
    starts = starts.astype(np.float32)
    actions = rng.uniform(-3, 3, starts.shape).astype(np.float32)
    n = len(starts)

    env = mjx_reach.make("WidowxReach-Fixed-v0", obs="paper", dynamics="kinematic")
    states = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), n))
    states = states.replace(info={**states.info, "target": jnp.asarray(starts)})
    out = jax.jit(jax.vmap(env.step))(states, jnp.asarray(actions))
    jax_target, jax_refused = np.asarray(out.info["target"]), np.asarray(out.metrics["rejected"])
    assert len(calls) == 1  # traced once

    gym = make_env("WidowxReach-Fixed-v0", backend="mujoco", obs="paper", dynamics="kinematic")
    gym.reset(seed=0)
    gym_target, gym_refused = [], []
    for start, action in zip(starts, actions, strict=True):
        gym._target = start.copy()
        obs, *_, info = gym.step(action)
        gym_target.append(obs[3:9])  # kinematic: the observed joints are the targets
        gym_refused.append(info["rejected"])
    gym.close()
    assert len(calls) == 1 + n

    safety = Safety(RobotConfig())
    commands = [safety.command(s, a) for s, a in zip(starts, actions, strict=True)]
    assert len(calls) == 1 + 2 * n
    safe_target = np.stack([c.target for c in commands])
    safe_refused = np.asarray([c.rejected for c in commands], np.float32)

    np.testing.assert_allclose(jax_target, safe_target, atol=1e-6)
    np.testing.assert_allclose(np.stack(gym_target), safe_target, atol=1e-6)
    np.testing.assert_array_equal(jax_refused, safe_refused)
    np.testing.assert_array_equal(np.asarray(gym_refused), safe_refused)
    assert 0 < safe_refused.sum() < n  # moves both kept and refused
