"""Where a random-goal policy fails: failure rates by goal azimuth and height.

Runs a policy file deterministically on the env it was trained on (the evaluation goals of
``mjx_reach.episodes.EVAL_SEED``) and tabulates, per azimuth band of the goal around the base
(0° = straight ahead, ±180° = behind) and per height band, how often the final distance misses
50 mm and 5 mm.

    python bench/goal_failures.py runs/ppo_env2/seed_0/policy.npz --episodes 1000
"""

from __future__ import annotations

import argparse

import jax
import numpy as np

from hardware.policy import load_policy
from mjx_reach import episodes, make

AZIMUTH_BANDS = ((0, 60), (60, 120), (120, 150), (150, 181))
HEIGHT_BANDS = ((0.26, 0.32), (0.32, 0.40))


def failures(path: str, n: int) -> list[dict]:
    """One row per azimuth × height band: goals in it and the share missed at 50 and 5 mm."""
    policy = load_policy(path)
    name, options = episodes.policy_options(policy.meta["env"])
    env = make(name, **options)
    params, act = episodes.jax_policy(policy)
    distances, _, _ = jax.jit(episodes.rollout_fn(env, act, n))(
        params, jax.random.PRNGKey(episodes.EVAL_SEED)
    )
    final = np.asarray(distances)[:, -1]
    goals = episodes.episode_goals(env, n)
    azimuth = np.abs(np.degrees(np.arctan2(goals[:, 1], goals[:, 0])))

    def row(band: str, inside: np.ndarray) -> dict:
        missed = final[inside]
        return {
            "band": band,
            "goals": int(inside.sum()),
            "miss_50mm": float(np.mean(missed > 0.05)),
            "miss_5mm": float(np.mean(missed > 0.005)),
        }

    rows = [row("all", np.ones(n, dtype=bool))]
    for a_low, a_high in AZIMUTH_BANDS:
        for z_low, z_high in HEIGHT_BANDS:
            inside = (azimuth >= a_low) & (azimuth < a_high)
            inside &= (goals[:, 2] >= z_low) & (goals[:, 2] < z_high)
            if inside.any():
                band = f"azimuth ±{a_low}-{min(a_high, 180)}°, z {z_low}-{z_high} m"
                rows.append(row(band, inside))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policies", nargs="+", help="policy.npz files of random-goal runs")
    parser.add_argument("--episodes", type=int, default=1000)
    args = parser.parse_args()
    for path in args.policies:
        print(f"{path}\n| band | goals | miss 50 mm | miss 5 mm |\n|---|---:|---:|---:|")
        for row in failures(path, args.episodes):
            cells = (row["band"], row["goals"], f"{row['miss_50mm']:.2f}", f"{row['miss_5mm']:.2f}")
            print("| " + " | ".join(map(str, cells)) + " |")


if __name__ == "__main__":
    main()
