"""Which Env2 goals can the arm reach at all? The ceiling of every success rate.

Samples arm joint angles uniformly within the joint limits, keeps the end-effector positions
inside the workspace box (a move that leaves it is rejected, so no reach may pass outside it),
and for goals drawn as Env2 draws them finds the nearest such position (k-d tree), then refines
the goals still farther than ``--refine-mm`` with a bounded local search over the joints (each
point checked inside the workspace). Prints the fraction of goals within each success radius.

    python bench/goal_reachability.py --goals 2000 --out runs/bench/goal_reachability.json
"""

from __future__ import annotations

import argparse
import functools
import json
import pathlib

import numpy as np
from scipy.optimize import minimize
from scipy.spatial import cKDTree

from hardware import kinematics, rules, widowx

LOW = np.asarray(widowx.TARGET_LOW[:5])
HIGH = np.asarray(widowx.TARGET_HIGH[:5])
WORKSPACE_LOW = np.asarray(widowx.WORKSPACE_LOW)
WORKSPACE_HIGH = np.asarray(widowx.WORKSPACE_HIGH)
in_workspace = functools.partial(rules.in_box, low=WORKSPACE_LOW, high=WORKSPACE_HIGH)


def refine(joints: np.ndarray, goal: np.ndarray) -> float:
    """Smallest end-effector distance to ``goal`` a bounded search from ``joints`` finds."""

    def squared_distance(q):
        ee = kinematics.end_effector(q)
        outside = np.sum(np.maximum(WORKSPACE_LOW - ee, 0) + np.maximum(ee - WORKSPACE_HIGH, 0))
        return float(np.sum((ee - goal) ** 2) + 10.0 * outside)

    bounds = list(zip(LOW, HIGH, strict=True))
    best = minimize(squared_distance, joints, method="L-BFGS-B", bounds=bounds)
    ee = kinematics.end_effector(best.x)
    return float(np.linalg.norm(ee - goal)) if in_workspace(ee) else np.inf


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=400_000, help="joint-space samples")
    parser.add_argument("--goals", type=int, default=2000, help="Env2 goals checked")
    parser.add_argument("--refine-mm", type=float, default=0.5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="runs/bench/goal_reachability.json")
    args = parser.parse_args()

    rng = np.random.default_rng(args.seed)
    joints = rng.uniform(LOW, HIGH, size=(args.samples, 5))
    ee = kinematics.end_effector(joints)
    inside = in_workspace(ee)
    joints, ee = joints[inside], ee[inside]
    goals = rng.uniform(widowx.GOAL_LOW, widowx.GOAL_HIGH, size=(args.goals, 3))
    distance, nearest = cKDTree(ee).query(goals)
    far = np.flatnonzero(distance > args.refine_mm / 1000)
    for i in far:
        distance[i] = min(distance[i], refine(joints[nearest[i]], goals[i]))

    reachable = {
        f"{t * 1000:g}mm": float(np.mean(distance <= t)) for t in widowx.SUCCESS_THRESHOLDS
    }
    worst = np.argsort(distance)[::-1][:10]
    result = {
        "goals": args.goals,
        "samples_in_workspace": int(inside.sum()),
        "refined": int(far.size),
        "reachable": reachable,
        "farthest": [
            {"goal": goals[i].round(4).tolist(), "distance_mm": round(1000 * distance[i], 2)}
            for i in worst
        ],
    }
    for radius, share in reachable.items():
        print(f"goals within {radius:>6}: {share:.4f}")
    print(
        "farthest:", ", ".join(f"{g['goal']} {g['distance_mm']} mm" for g in result["farthest"][:5])
    )
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
