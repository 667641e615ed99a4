"""Which Env2 goals can the arm reach at all? The ceiling of every success rate.

Samples arm joint angles uniformly within the joint limits, keeps the end-effector positions
inside the workspace box (a move that leaves it is rejected, so no reach may pass outside it),
and for goals drawn as Env2 draws them finds the nearest such position (k-d tree), then refines
the goals still farther than ``--refine-mm`` with a bounded local search over the joints (each
point checked inside the workspace). Prints the fraction of goals within each success radius.

``--min-steps K`` also bounds, for the first K goals, how many control steps any policy needs
from the reset pose to come within 4 mm (``min_steps``: every joint moving at its per-step
bound at once, the path's workspace box ignored, so a lower bound), and compares goals behind
and low (|azimuth| > 120°, z < 0.32 m) with the rest against the 100-step episode.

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
RESET = np.asarray(widowx.RESET_POSE[:5])
BOUNDS = np.asarray(widowx.ACTION_BOUNDS[:5])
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


def steps_from_reset(joints: np.ndarray) -> np.ndarray:
    """Control steps from the reset pose to ``joints`` with every joint at its per-step bound."""
    return np.max(np.abs(joints - RESET) / BOUNDS, axis=-1)


def min_steps(goal: np.ndarray, starts: np.ndarray, radius: float = 0.004) -> float:
    """Fewest control steps to any configuration within ``radius`` of ``goal`` (inf if none
    found): min T subject to |q_i − reset_i| ≤ T·bound_i and |FK(q) − goal| ≤ radius, solved
    by SLSQP from each of ``starts`` (joint configurations near the goal)."""

    def near(x):
        return radius**2 - np.sum((kinematics.end_effector(x[:5]) - goal) ** 2)

    def within_bounds(x):
        return np.concatenate([x[5] * BOUNDS - (x[:5] - RESET), x[5] * BOUNDS + (x[:5] - RESET)])

    constraints = [{"type": "ineq", "fun": near}, {"type": "ineq", "fun": within_bounds}]
    bounds = [*zip(LOW, HIGH, strict=True), (0.0, None)]
    best = np.inf
    for start in starts:
        x0 = np.append(start, steps_from_reset(start))
        res = minimize(lambda x: x[5], x0, method="SLSQP", bounds=bounds, constraints=constraints)
        if near(res.x) >= -1e-7 and np.all(within_bounds(res.x) >= -1e-6):
            best = min(best, float(res.x[5]))
    return best


def time_bounds(goals, joints, ee, starts: int = 8) -> dict:
    """``min_steps`` of each goal from the ``starts`` sampled configurations within 30 mm of it
    that are quickest to reach, summarised for goals behind and low against the rest."""
    tree, steps = cKDTree(ee), steps_from_reset(joints)
    bound = np.full(len(goals), np.inf)
    for i, goal in enumerate(goals):
        near = np.asarray(tree.query_ball_point(goal, 0.03), dtype=int)
        if near.size:
            bound[i] = min_steps(goal, joints[near[np.argsort(steps[near])[:starts]]])
    azimuth = np.abs(np.degrees(np.arctan2(goals[:, 1], goals[:, 0])))
    behind_low = (azimuth > 120) & (goals[:, 2] < 0.32)
    found = np.isfinite(bound)

    def summary(mask):
        b = bound[mask & found]
        return {
            "goals": int(mask.sum()),
            "unsolved": int((mask & ~found).sum()),
            "median": float(np.median(b)),
            "p90": float(np.percentile(b, 90)),
            **{f"over_{n}": float(np.mean(b > n)) for n in (50, 70, 90)},
        }

    return {"behind_low": summary(behind_low), "rest": summary(~behind_low)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=400_000, help="joint-space samples")
    parser.add_argument("--goals", type=int, default=2000, help="Env2 goals checked")
    parser.add_argument("--refine-mm", type=float, default=0.5)
    parser.add_argument("--min-steps", type=int, default=0, help="goals to bound the time of")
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
    if args.min_steps:
        result["min_steps"] = time_bounds(goals[: args.min_steps], joints, ee)
    for radius, share in reachable.items():
        print(f"goals within {radius:>6}: {share:.4f}")
    for band, row in result.get("min_steps", {}).items():
        print(f"min steps to 4 mm, {band}: " + ", ".join(f"{k} {v:.3g}" for k, v in row.items()))
    print(
        "farthest:", ", ".join(f"{g['goal']} {g['distance_mm']} mm" for g in result["farthest"][:5])
    )
    out = pathlib.Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
