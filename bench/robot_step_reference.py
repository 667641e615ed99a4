"""The robot step's reference, measured on the servo emulator: command vs measured joints.

Our runner (and every simulator) adds a policy's scaled action to the previous *command*; the
study's physical env added it to the *measured* joints. This runs one policy file through
``hardware.runner.Runner`` against ``hardware.emulator.Emulator`` with each
``control.step_reference`` and prints the study's metrics (same random goals for both).

    python bench/robot_step_reference.py POLICY.npz [--episodes 10] [--goal random]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from hardware.config import RobotConfig  # noqa: E402
from hardware.emulator import Emulator  # noqa: E402
from hardware.policy import load_policy  # noqa: E402
from hardware.runner import Runner  # noqa: E402

SPEEDUP = 20.0
KEYS = ("return", "success_50mm", "success_20mm", "success_10mm", "success_5mm")


def measure(policy_path: str, episodes: int, goal: str, reference: str) -> dict:
    """Metrics of ``episodes`` emulator episodes with the shipped 10 Hz / 1 rad/s ratio (a
    full-bound step takes half a period) at a bus timing that survives a loaded machine: a
    1 Hz config (two 202 ms tries fit its period) whose loop runs on a 20x clock (a 50 ms real
    period) with a 2 rad/s speed cap."""
    config = RobotConfig(
        latency_timer_ms=100.0,
        rate_hz=1.0,
        moving_speed=2.0,
        reset_timeout=200.0,
        step_reference=reference,
        rate_tolerance=5.0,  # the loop runs on a fast clock: only a loop 6x too slow stops
    )
    policy = load_policy(policy_path)
    with Emulator.for_config(config, transport="socket") as emu:
        runner = Runner(
            config,
            policy,
            goal,
            emu.path,
            seed=0,
            out=lambda _: None,
            clock=lambda: SPEEDUP * time.monotonic(),
        )
        start = time.monotonic()
        summary = runner.run(episodes)
    out = {k: summary[k] for k in KEYS}
    out["final_distance_mm"] = 1000 * summary["final_distance"]
    out["wall_s"] = time.monotonic() - start
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("policy")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--goal", default="random", choices=("fixed", "random"))
    args = parser.parse_args()
    results = {
        ref: measure(args.policy, args.episodes, args.goal, ref) for ref in ("command", "measured")
    }
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
