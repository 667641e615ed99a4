"""Replay buffer and HER invariants: ring order, filled-slot sampling, episode bounds, relabels."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from train import her, replay

N_ENVS, ROWS, STEPS, MAX_LEN = 3, 16, 40, 7


def tagged_stream(seed=0):
    """Per-step transitions whose goals encode (episode id, absolute time, env), with episodes
    of random lengths 1..MAX_LEN per env (early terminations and time limits mixed)."""
    rng = np.random.default_rng(seed)
    ep_id, left = np.arange(N_ENVS) * 1000.0, rng.integers(1, MAX_LEN + 1, N_ENVS)
    steps = []
    for t in range(STEPS):
        left = left - 1
        done = (left == 0).astype(np.float32)
        tag = np.stack([ep_id, np.full(N_ENVS, t), np.arange(N_ENVS)], -1).astype(np.float32)
        obs = {
            "achieved_goal": tag,
            "desired_goal": np.full((N_ENVS, 3), -1.0, np.float32),
            "observation": tag,
        }
        steps.append(
            {
                "obs": obs,
                "next_obs": obs,
                "action": tag[:, 1:2],
                "done": done,
                "reward": np.zeros(N_ENVS, np.float32),
                "termination": done * (rng.random(N_ENVS) < 0.5),
            }
        )
        ep_id = ep_id + done
        left = np.where(done > 0, rng.integers(1, MAX_LEN + 1, N_ENVS), left)
    return steps


def zero_reward(achieved, desired):
    return jnp.zeros(achieved.shape[0])


def fill(steps, rows=ROWS):
    example = {k: v for k, v in steps[0].items() if k != "done"}
    buf = replay.init(jax.tree.map(jnp.asarray, example), rows)
    insert = jax.jit(replay.insert)
    for s in steps:
        buf = insert(buf, {k: v for k, v in s.items() if k != "done"}, jnp.asarray(s["done"]))
    return buf


@pytest.fixture(scope="module")
def stream():
    steps = tagged_stream()
    return steps, fill(steps)


def her_batch(buf, key, n, *, strategy="future", prob=1.0, reward=None, stop=None):
    """``n`` transitions drawn by ``her.sample`` (jitted) at this module's episode length."""
    return jax.jit(
        lambda b, k: her.sample(
            b,
            k,
            n,
            strategy=strategy,
            prob=prob,
            max_len=MAX_LEN,
            compute_reward=reward or zero_reward,
            stop_distance=stop,
        )
    )(buf, key)


def test_ring_wraps_around_keeping_the_newest_rows(stream):
    steps, buf = stream
    assert int(buf.count) == STEPS and int(buf.size) == ROWS and int(buf.oldest) == STEPS - ROWS
    times = np.asarray(buf.data["action"][:, 0, 0])
    for row in range(ROWS):  # row r holds the newest absolute time t with t % ROWS == r
        assert times[row] == max(t for t in range(STEPS) if t % ROWS == row)


def test_sampling_draws_only_filled_slots(stream):
    steps = tagged_stream()[:5]  # 5 of 16 rows filled
    batch = jax.jit(replay.sample, static_argnums=2)(fill(steps), jax.random.PRNGKey(0), 2000)
    times = np.asarray(batch["action"][:, 0])
    assert set(np.unique(times)) == set(range(5))
    tau, env = jax.jit(replay.sample_index, static_argnums=2)(
        stream[1], jax.random.PRNGKey(1), 2000
    )
    assert int(tau.min()) >= STEPS - ROWS and int(tau.max()) < STEPS
    assert set(np.unique(np.asarray(env))) == set(range(N_ENVS))


def test_episode_bounds_match_a_brute_force_scan(stream):
    steps, buf = stream
    done = np.stack([s["done"] for s in steps])
    tau = jnp.repeat(jnp.arange(STEPS - ROWS, STEPS), N_ENVS)
    env = jnp.tile(jnp.arange(N_ENVS), ROWS)
    start, end = jax.jit(replay.episode_bounds, static_argnums=3)(buf, tau, env, MAX_LEN)
    columns = (np.asarray(tau), np.asarray(env), np.asarray(start), np.asarray(end))
    for t, n, s, e in zip(*columns, strict=True):
        first = t
        while first > 0 and not done[first - 1, n]:
            first -= 1
        last = t
        while last < STEPS - 1 and not done[last, n]:
            last += 1
        assert s == max(first, STEPS - ROWS), (t, n)
        assert e == last, (t, n)


@pytest.mark.parametrize("strategy", her.STRATEGIES)
def test_her_goals_come_from_the_same_episode(stream, strategy):
    steps, buf = stream

    def reward(achieved, desired):
        return -jnp.sum((achieved - desired) ** 2, -1)

    batch = her_batch(buf, jax.random.PRNGKey(2), 4000, strategy=strategy, reward=reward, stop=0.5)
    batch = jax.device_get(batch)
    tag, goal = batch["next_obs"]["achieved_goal"], batch["obs"]["desired_goal"]
    np.testing.assert_array_equal(goal, batch["next_obs"]["desired_goal"])
    assert (goal[:, 0] == tag[:, 0]).all() and (goal[:, 2] == tag[:, 2]).all()  # same episode
    assert goal[:, 1].min() >= STEPS - ROWS
    if strategy == "future":
        assert (goal[:, 1] >= tag[:, 1]).all()
        assert (goal[:, 1] > tag[:, 1]).any() and (goal[:, 1] == tag[:, 1]).any()
    np.testing.assert_allclose(batch["reward"], -np.sum((tag - goal) ** 2, -1))
    reached = np.linalg.norm(tag - goal, axis=-1) < 0.5
    np.testing.assert_array_equal(batch["termination"], reached.astype(np.float32))


def test_her_final_goal_is_the_last_step_held(stream):
    steps, buf = stream
    done = np.stack([s["done"] for s in steps])
    batch = her_batch(buf, jax.random.PRNGKey(3), 500, strategy="final")
    tag, goal = (
        np.asarray(batch["next_obs"]["achieved_goal"]),
        np.asarray(batch["obs"]["desired_goal"]),
    )
    for (_, t, n), g in zip(tag.astype(int), goal[:, 1].astype(int), strict=True):
        assert done[g, n] or g == STEPS - 1
        assert not done[t:g, n].any()


def test_relabel_probability_follows_k(stream):
    _, buf = stream
    batch = her_batch(buf, jax.random.PRNGKey(4), 20000, prob=her.relabel_prob(4))
    assert her.relabel_prob(4) == pytest.approx(0.8)
    assert float(batch["relabelled"].mean()) == pytest.approx(0.8, abs=0.02)
    kept = np.asarray(batch["relabelled"]) == 0
    assert (np.asarray(batch["obs"]["desired_goal"])[kept] == -1.0).all()


def test_her_keeps_the_stored_penalty_beside_the_relabelled_goal_reward():
    """A transition's ``penalty`` (the env's reward terms beyond the goals, e.g. the workspace
    penalty of a refused move) is subtracted from the recomputed goal reward, so relabelling
    keeps it: the step's penalty is tagged with its time."""
    steps = [{**s, "penalty": s["obs"]["achieved_goal"][:, 1] * 0.01} for s in tagged_stream(1)]
    batch = her_batch(fill(steps), jax.random.PRNGKey(5), 2000, prob=0.5)
    time = np.asarray(batch["next_obs"]["achieved_goal"])[:, 1]
    np.testing.assert_allclose(batch["reward"], -0.01 * time, rtol=1e-6)
    assert 0.4 < float(batch["relabelled"].mean()) < 0.6 and time.max() > 0
