"""The study's baseline on CPU: SB3 SAC+HER on Env2 (dict obs, one MuJoCo C env), success vs wall.

Trains ``sb3_sac_her`` with its bundled settings (``train/hparams/sb3_sac_her.yaml``: one env,
VecNormalize, HER future k=4, the study's −d² reward) and every ``--eval-every`` env steps
pauses the clock for a deterministic evaluation (``train.sb3.evaluate``). The JSON curve
(training wall time, SR@50/20/5) is what ``bench/offpolicy.py --sb3`` compares our GPU
curve against: the time each needs to first reach the best success SB3 reached.

    python bench/sb3_baseline.py --steps 100000 --out runs/bench/sb3_sac_her.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

ENV = "WidowxReach-Random-v0"
KEYS = ("success_50mm", "success_20mm", "success_5mm", "return", "final_distance")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=100_000, help="env steps (the study: 200k)")
    p.add_argument("--eval-every", type=int, default=10_000, help="env steps between evals")
    p.add_argument("--episodes", type=int, default=50, help="episodes per evaluation")
    p.add_argument("--time-limit", type=float, default=1800.0, help="training wall s at most")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, required=True, help="JSON curve")
    args = p.parse_args(argv)

    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    from train import sb3
    from train.config import RunConfig, resolve

    torch.set_num_threads(1)
    algo = "sb3_sac_her"
    run, cfg = resolve(sb3.config_class(algo), RunConfig(algo=algo, env=ENV), [], ENV, "dict")
    venv = sb3.make_vec_env(run, cfg)
    model = sb3.build_model(algo, cfg, venv, args.seed)
    curve: list[dict] = []

    class Evaluate(BaseCallback):
        """Deterministic evaluation every ``eval_every`` steps; its time is not training time."""

        def _on_training_start(self) -> None:
            self.train_wall, self.mark, self.next_eval = 0.0, time.perf_counter(), args.eval_every

        def _on_step(self) -> bool:
            if self.num_timesteps < self.next_eval:
                return True
            self.train_wall += time.perf_counter() - self.mark
            self.next_eval += args.eval_every
            m = sb3.evaluate(model, venv, run, cfg.backend, args.episodes)
            curve.append(
                {
                    "env_steps": self.num_timesteps,
                    "wall_s": self.train_wall,
                    **{k: float(m[k]) for k in KEYS},
                }
            )
            print(json.dumps(curve[-1]), flush=True)
            save()
            self.mark = time.perf_counter()
            return self.train_wall < args.time_limit

    def save() -> None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        best = {k: max(r[k] for r in curve) for k in KEYS[:3]}
        args.out.write_text(
            json.dumps(
                {
                    "algo": algo,
                    "env": ENV,
                    "obs": "dict",
                    "backend": cfg.backend,
                    "config": cfg.to_dict(),
                    "episodes": args.episodes,
                    "best": best,
                    "curve": curve,
                },
                indent=2,
                default=str,
            )
        )

    model.learn(args.steps, callback=Evaluate())
    venv.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
