"""The Env2 goal region against what the arm can reach (``bench/goal_reachability.py``): the
ceiling of every random-goal success rate."""

from __future__ import annotations

import json

import numpy as np

from hardware import kinematics
from tests.bench_scripts import load

reach = load("goal_reachability")


def test_refine_reaches_a_goal_made_by_the_arm_itself():
    rng = np.random.default_rng(3)
    joints = rng.uniform(reach.LOW, reach.HIGH, size=(4000, 5))
    ee = kinematics.end_effector(joints)
    inside = np.flatnonzero(reach.in_workspace(ee))
    target, start = joints[inside[0]], joints[inside[1]]
    goal = kinematics.end_effector(target)
    assert np.linalg.norm(kinematics.end_effector(start) - goal) > 0.02  # a real search
    assert reach.refine(start, goal) < 0.001


def test_almost_every_env2_goal_is_reachable_within_5mm(tmp_path, monkeypatch):
    out = tmp_path / "reach.json"
    argv = ["goal_reachability.py", "--samples", "100000", "--goals", "150", "--out", str(out)]
    monkeypatch.setattr("sys.argv", argv)
    reach.main()
    result = json.loads(out.read_text())
    assert result["reachable"]["10mm"] == 1.0
    assert result["reachable"]["5mm"] >= 0.98
    for far in result["farthest"][:3]:  # the misses sit straight behind the base, if any
        x, y, _ = far["goal"]
        assert far["distance_mm"] < 10
        assert far["distance_mm"] < 1 or (x < 0 and abs(y) < 0.02)


def test_min_steps_is_zero_at_the_reset_pose_and_bounded_by_a_known_reach():
    goal_at_reset = kinematics.end_effector(reach.RESET)
    assert reach.min_steps(goal_at_reset, reach.RESET[None]) < 0.5
    rng = np.random.default_rng(5)
    joints = rng.uniform(reach.LOW, reach.HIGH, size=(4000, 5))
    ee = kinematics.end_effector(joints)
    q = joints[np.flatnonzero(reach.in_workspace(ee))[0]]
    known = float(reach.steps_from_reset(q))  # reaching q itself takes this many steps
    bound = reach.min_steps(kinematics.end_effector(q), q[None])
    assert bound <= known + 1e-6
    # every point of the arm lies within 0.5 m of every joint axis, so one step moves the end
    # effector at most 0.5 m × the sum of the per-step joint bounds: the bound's own lower limit
    far = np.linalg.norm(kinematics.end_effector(q) - goal_at_reset)
    assert far > 0.05
    assert bound >= (far - 0.004) / (0.5 * reach.BOUNDS.sum()) - 1e-6
