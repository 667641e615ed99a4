"""Where a random-goal policy fails, and why: failure rates by goal azimuth and height, and what
the arm is doing at the end of the episodes that miss 5 mm.

Runs a policy file deterministically on the env it was trained on (the evaluation goals of
``mjx_reach.episodes.EVAL_SEED``) and tabulates, per azimuth band of the goal around the base
(0° = straight ahead, ±180° = behind) and per height band, how often the final distance misses
50 mm and 5 mm. Then, for the 5 mm misses, the share of them in each state at the last step
(``miss_causes``; one episode may count in several):

* ``left``: the episode was within the radius at an earlier step and is not at the end (it
  reached the goal and drifted or stepped out again);
* ``closing``: the distance still fell by over 1 mm in the last 10 steps (out of time);
* ``stalled``: no joint moved in the last 10 steps (every move rejected, or actions at zero);
* ``joint_limit``: some arm joint sits at its target limit;
* ``base_off``: the base points over 0.3 rad away from the goal's azimuth;
* ``base_wrong_way``: the goal is behind (|azimuth| > 90°) and the base turned round the other
  side to it (angle and azimuth of opposite signs), so joint 1's ±3.1 rad stop holds it short.

``--action-noise 0.01 0.1`` also plays the same goals with Gaussian noise of each standard
deviation added to the policy's actions (clipped to [-1, 1]): whether the misses are a
deterministic policy repeating one move, which a little noise would break, or where the policy
means to go. ``--hold joint_5 gripper`` plays them once more with those degrees of freedom's
actions set to 0 (neither moves the end effector): whether the policy's use of them (a wrist
turning through the episode changes the policy's input) costs it the goal.

    python bench/goal_failures.py runs/ppo_env2/seed_0/policy.npz --episodes 1000 \
        --action-noise 0.01 0.03 0.1 --hold joint_5 gripper --out docs/bench/goal_failures.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from hardware import widowx
from hardware.policy import load_policy
from mjx_reach import episodes, make

AZIMUTH_BANDS = ((0, 60), (60, 120), (120, 150), (150, 181))
HEIGHT_BANDS = ((0.26, 0.32), (0.32, 0.40))
LOW = np.asarray(widowx.TARGET_LOW[:5])
HIGH = np.asarray(widowx.TARGET_HIGH[:5])
TAIL = 10  # last steps looked at
CLOSING_M = 0.001
MOVING_RAD = 1e-4
LIMIT_RAD = 1e-3
BASE_OFF_RAD = 0.3


def miss_causes(distances, joints, goals, threshold: float = 0.005) -> dict:
    """Share of the episodes missing ``threshold`` at the end that are in each state above.

    ``distances`` (E, T), ``joints`` (E, T, ≥5: arm joints at every step), ``goals`` (E, 3).
    """
    distances, joints, goals = map(np.asarray, (distances, joints, goals))
    missed = distances[:, -1] > threshold
    last, before = joints[:, -1, :5], joints[:, -1 - TAIL, :5]
    azimuth = np.arctan2(goals[:, 1], goals[:, 0])
    base = last[:, 0]
    off = np.abs((base - azimuth + np.pi) % (2 * np.pi) - np.pi) > BASE_OFF_RAD
    states = {
        "left": np.any(distances[:, :-1] <= threshold, axis=1),
        "closing": distances[:, -1 - TAIL] - distances[:, -1] > CLOSING_M,
        "stalled": np.all(np.abs(last - before) < MOVING_RAD, axis=1),
        "joint_limit": np.any((last <= LOW + LIMIT_RAD) | (last >= HIGH - LIMIT_RAD), axis=1),
        "base_off": off,
        "base_wrong_way": (np.abs(azimuth) > np.pi / 2)
        & (np.abs(base) > np.pi / 2)
        & (np.sign(base) != np.sign(azimuth)),
    }
    shares = {k: float(v[missed].mean()) if missed.any() else 0.0 for k, v in states.items()}
    return {"missed": int(missed.sum()), **shares}


def _policy_env(path: str):
    """The env a policy file was trained on, and its weights and jnp forward pass."""
    policy = load_policy(path)
    name, options = episodes.policy_options(policy.meta["env"])
    return make(name, **options), *episodes.jax_policy(policy)


def failures(path: str, n: int) -> tuple[list[dict], dict]:
    """Rows per azimuth × height band (goals in it, share missed at 50 and 5 mm) and the
    ``miss_causes`` of the 5 mm misses."""
    env, params, act = _policy_env(path)
    distances, _, _, paper = jax.jit(episodes.rollout_fn(env, act, n, record=True))(
        params, jax.random.PRNGKey(episodes.EVAL_SEED)
    )
    distances = np.asarray(distances)
    final = distances[:, -1]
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
    joints = np.asarray(paper)[:, 1:, 3:8]  # observed arm joints after every step
    return rows, miss_causes(distances, joints, goals)


def held_success(path: str, n: int, held) -> dict:
    """SR@50 and SR@5 of the policy on the same goals, deterministic, with the actions of the
    degrees of freedom ``held`` (names of ``widowx.ACTUATED``) set to 0."""
    unknown = sorted(set(held) - set(widowx.ACTUATED))
    if unknown:
        raise SystemExit(f"--hold: unknown {unknown}; choose from {widowx.ACTUATED}")
    env, params, act = _policy_env(path)
    still = jnp.asarray([name in held for name in widowx.ACTUATED])

    def holding(params, obs):
        return jnp.where(still, 0.0, act(params, obs))

    run = jax.jit(episodes.rollout_fn(env, holding, n))
    final = np.asarray(run(params, jax.random.PRNGKey(episodes.EVAL_SEED))[0])[:, -1]
    return {
        "held": list(held),
        "success_50mm": float(np.mean(final <= 0.05)),
        "success_5mm": float(np.mean(final <= 0.005)),
    }


def noisy_success(path: str, n: int, sigmas) -> list[dict]:
    """Mean final distance, SR@50 and SR@5 of the policy on the same goals with N(0, σ²)
    added to its actions."""
    env, params, act = _policy_env(path)

    def noisy(sigma):
        def sample(params, obs, key):
            action = act(params, obs)
            return jnp.clip(action + sigma * jax.random.normal(key, action.shape), -1.0, 1.0)

        return sample

    rows = []
    for sigma in sigmas:
        run = jax.jit(episodes.rollout_fn(env, noisy(sigma), n, noisy=True))
        final = np.asarray(run(params, jax.random.PRNGKey(episodes.EVAL_SEED))[0])[:, -1]
        rows.append(
            {
                "sigma": sigma,
                "final_distance": float(np.mean(final)),
                "success_50mm": float(np.mean(final < 0.05)),
                "success_5mm": float(np.mean(final < 0.005)),
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policies", nargs="+", help="policy.npz files of random-goal runs")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--action-noise", type=float, nargs="*", default=[], metavar="SIGMA")
    parser.add_argument("--hold", nargs="*", default=[], metavar="DOF", help="e.g. joint_5 gripper")
    parser.add_argument("--out", type=Path, help="also write every policy's rows and causes here")
    args = parser.parse_args()
    record = {"episodes": args.episodes, "jax": jax.__version__, "policies": {}}
    for path in args.policies:
        rows, causes = failures(path, args.episodes)
        record["policies"][path] = {"bands": rows, "miss_causes_5mm": causes}
        if args.action_noise:
            noise = noisy_success(path, args.episodes, [0.0, *args.action_noise])
            record["policies"][path]["action_noise"] = noise
        if args.hold:
            record["policies"][path]["held"] = held_success(path, args.episodes, args.hold)
        print(f"{path}\n| band | goals | miss 50 mm | miss 5 mm |\n|---|---:|---:|---:|")
        for row in rows:
            cells = (row["band"], row["goals"], f"{row['miss_50mm']:.2f}", f"{row['miss_5mm']:.2f}")
            print("| " + " | ".join(map(str, cells)) + " |")
        shares = ", ".join(f"{k} {v:.2f}" for k, v in causes.items() if k != "missed")
        print(f"{causes['missed']} episodes miss 5 mm; at their end: {shares}")
        if "held" in record["policies"][path]:
            held = record["policies"][path]["held"]
            print(
                f"{', '.join(held['held'])} held: SR@50 {held['success_50mm']:.3f}, "
                f"SR@5 {held['success_5mm']:.3f}"
            )
        for row in record["policies"][path].get("action_noise", []):
            print(
                f"action noise σ {row['sigma']:g}: SR@50 {row['success_50mm']:.3f}, "
                f"SR@5 {row['success_5mm']:.3f}"
            )
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    main()
