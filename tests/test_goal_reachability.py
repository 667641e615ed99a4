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
