"""The failure anatomy of ``bench/goal_failures.py`` on hand-made traces whose causes are known."""

from __future__ import annotations

import numpy as np
import pytest

from tests.bench_scripts import load

failures = load("goal_failures")
T = 100


def trace(final_mm: float, *, closing=False, stalled=False, limit=False, base=0.0, left=False):
    """One episode: distances (T,), joints (T, 5) ending with the base at ``base`` rad."""
    d = np.full(T, final_mm / 1000)
    if closing:
        d[: T - 5] += 0.01  # 10 mm farther a few steps before the end
    if left:
        d[T // 2] = 0.002  # within 5 mm half-way through
    joints = np.zeros((T, 5)) + np.linspace(0, 0.5, T)[:, None] * (not stalled)
    joints[:, 0] += base - joints[-1, 0]
    if limit:
        joints[-1, 1] = failures.HIGH[1]
    return d, joints


def causes(episodes, goals):
    distances = np.stack([d for d, _ in episodes])
    joints = np.stack([j for _, j in episodes])
    return failures.miss_causes(distances, joints, np.asarray(goals))


def test_each_cause_is_found_only_where_it_is():
    front, behind_left = [0.1, 0.0, 0.3], [-0.1, 0.01, 0.3]  # azimuths 0 and ≈ +3.04 rad
    out = causes(
        [
            trace(2.0),  # success: not counted
            trace(30.0, closing=True),
            trace(30.0, stalled=True),
            trace(30.0, limit=True),
            trace(30.0, base=1.0),  # 1 rad off a goal in front
            trace(30.0, base=-3.0),  # round the wrong side of a goal behind on the left
            trace(30.0, left=True),
        ],
        [front, front, front, front, front, behind_left, front],
    )
    assert out["missed"] == 6
    for cause in ("left", "closing", "stalled", "joint_limit", "base_off", "base_wrong_way"):
        assert out[cause] == pytest.approx(1 / 6), cause


def test_the_seam_behind_the_base_is_measured_around_the_circle():
    goal = [-0.1, -0.0001, 0.3]  # azimuth ≈ −π
    out = causes([trace(30.0, base=3.1)], [goal])  # +3.1 rad is 0.04 rad from −π...
    assert out["base_off"] == 0.0
    assert out["base_wrong_way"] == 1.0  # ...but on the far side of joint 1's stop


def test_no_miss_gives_zero_shares():
    out = causes([trace(1.0), trace(4.0)], [[0.1, 0, 0.3]] * 2)
    assert out == {"missed": 0, **dict.fromkeys(out.keys() - {"missed"}, 0.0)}


def test_action_noise_zero_is_the_deterministic_evaluation_and_noise_moves_the_arm(tmp_path):
    """σ 0 scores the policy as ``eval.rollout`` does on the same goals; a large σ changes it."""
    from policies import random_layers, write_policy

    from eval.rollout import stacked_rollouts
    from hardware.policy import load_policy
    from mjx_reach import episodes, make

    path = write_policy(
        tmp_path / "p.npz",
        random_layers(np.random.default_rng(0), "goal"),
        goal="random",
        episode_length=20,
    )
    rows = failures.noisy_success(str(path), 64, [0.0, 1.0])
    policy = load_policy(path)
    name, options = episodes.policy_options(policy.meta["env"])
    params, act = episodes.jax_policy(policy)
    stacked = {k: v[None] for k, v in params.items() if k != "layers"}
    stacked["layers"] = [(k[None], b[None]) for k, b in params["layers"]]
    final = stacked_rollouts(make(name, **options), act, stacked, 64).distances[0, :, -1]
    assert rows[0]["final_distance"] == pytest.approx(float(np.mean(final)), rel=1e-6)
    assert rows[0]["success_50mm"] == pytest.approx(np.mean(final < 0.05))
    assert abs(rows[1]["final_distance"] - rows[0]["final_distance"]) > 1e-3


def test_holding_every_dof_keeps_the_arm_at_its_reset_pose(tmp_path):
    """``--hold`` with all six DoFs: no action reaches the arm, so the final distance is the
    reset pose's to each goal; an unknown name is refused with the valid ones."""
    from policies import random_layers, write_policy

    from hardware import widowx
    from hardware.kinematics import end_effector
    from mjx_reach import episodes, make, task

    path = write_policy(
        tmp_path / "p.npz",
        random_layers(np.random.default_rng(0), "goal"),
        goal="random",
        episode_length=20,
    )
    out = failures.held_success(str(path), 64, widowx.ACTUATED)
    goals = episodes.episode_goals(make("WidowxReach-Random-v0", episode_length=20), 64)
    d = np.linalg.norm(goals - end_effector(task.RESET_POSE), axis=-1)
    assert out["success_50mm"] == pytest.approx(np.mean(d <= 0.05))
    assert 0 < out["success_50mm"] < 1 and out["held"] == list(widowx.ACTUATED)
    with pytest.raises(SystemExit, match="joint_6"):
        failures.held_success(str(path), 4, ["joint_6"])
