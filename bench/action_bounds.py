"""Where an on-policy run's Gaussian means sit against the action bounds, per seed.

Plays every seed of a run (its final checkpoint) deterministically on the goals of
``EVAL_SEED`` and records, per seed: SR@5, the learnt log-std per action, the share of steps
whose mean lies beyond ±1 per action (the env clips those to the bound, so their samples all
act alike and the policy gradient of that action vanishes), and, over the episodes that miss
5 mm, the mean action of the last 20 steps and the final joint targets (a joint at its stop).

    python bench/action_bounds.py runs/a2c_env2 --episodes 500 --out docs/bench/x.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import mjx_reach
from mjx_reach.episodes import EVAL_SEED
from train.runner import load_config
from train.study import final_state


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    run, cfg = load_config(args.run_dir)
    trainer, state, cfg = final_state(args.run_dir, run, cfg)
    env = mjx_reach.make(run.env, **run.env_kwargs())
    keys = jax.random.split(jax.random.PRNGKey(EVAL_SEED), args.episodes)

    def episode(seed_state, key):
        def step(s, _):
            mean = trainer.policy_mean(seed_state, s.obs)
            s = env.step(s, jnp.clip(mean, -1.0, 1.0))
            return s, (mean, s.metrics["distance"], s.info["target"])

        _, (means, distance, targets) = jax.lax.scan(
            step, env.reset(key), None, env.config.episode_length
        )
        return means, distance[-1], targets[-1]

    play = jax.jit(jax.vmap(lambda s: jax.vmap(lambda k: episode(s, k))(keys)))
    means, final, targets = map(np.asarray, jax.device_get(play(state)))

    def rounded(values) -> list[float]:
        return [round(float(v), 3) for v in values]

    rows = {}
    for i in range(run.seeds):
        miss = final[i] > 0.005
        rows[str(run.seed + i)] = {
            "success_5mm": float(1 - miss.mean()),
            "log_std": rounded(np.asarray(state.log_std[i])),
            "mean_beyond_bounds": rounded((np.abs(means[i]) > 1).mean(axis=(0, 1))),
            "misses_last20_mean": rounded(means[i][miss][:, -20:].mean(axis=(0, 1)))
            if miss.any()
            else None,
            "misses_final_targets_median": rounded(np.median(targets[i][miss], 0))
            if miss.any()
            else None,
        }
        print(i, json.dumps(rows[str(run.seed + i)]))
    if args.out:
        args.out.write_text(json.dumps({"run": str(args.run_dir), "seeds": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
