"""Robot-PC benchmark: NumPy policy inference per step and the control loop vs the emulator.

    python bench/policy_inference.py [--steps 50] [--append docs/benchmarks.md]

Measures (1) ``Policy.act`` on one observation for the default MLP sizes (target <= 100 µs),
(2) one full step's work (read 6 servos, observation with NumPy FK, policy, safety, sync
write) against the pty emulator, and (3) the 10 Hz loop's period with the shipped config.
"""

from __future__ import annotations

import argparse
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from hardware import observation
from hardware.config import RobotConfig
from hardware.driver import Driver
from hardware.emulator import Emulator
from hardware.kinematics import end_effector
from hardware.policy import load_policy
from hardware.runner import Runner
from hardware.safety import Safety
from train.common import PolicyExport
from train.export import export_policy

NETS = {"PPO 64x64 tanh": ((64, 64), "tanh"), "SAC/TD3 256x256 relu": ((256, 256), "relu")}


def make_policy(path: Path, hidden, activation: str, steps: int = 100):
    rng = np.random.default_rng(0)
    sizes = [15, *hidden, 6]
    pairs = zip(sizes[:-1], sizes[1:], strict=True)
    layers = [(rng.normal(0, 1 / np.sqrt(a), (a, b)), np.zeros(b)) for a, b in pairs]
    exported = PolicyExport(layers, np.zeros(15), np.ones(15), True, activation, "tanh")
    env = {"obs": "goal", "episode_length": steps}
    path = export_policy(
        path, exported, algorithm="bench", seed=0, env_name="WidowxReach-Fixed-v0", env_kwargs=env
    )
    return load_policy(path)


def per_call_us(fn, n: int = 2000, repeats: int = 7) -> float:
    """Median over ``repeats`` of the mean time of ``n`` calls, in µs."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(n):
            fn()
        times.append((time.perf_counter() - start) / n * 1e6)
    return float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=50, help="10 Hz loop steps to time")
    parser.add_argument("--append", help="markdown file to append the results section to")
    parser.add_argument("--machine", default=f"{platform.processor() or platform.machine()}")
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp())
    obs = np.random.default_rng(1).normal(size=15)
    lines = []
    for name, (hidden, act) in NETS.items():
        policy = make_policy(tmp / "p.npz", hidden, act)
        lines.append(
            f"| `Policy.act`, {name} | {per_call_us(lambda p=policy: p.act(obs)):.1f} µs |"
        )

    config = RobotConfig(latency_timer_ms=1.0, rate_hz=100.0)
    policy = make_policy(tmp / "p.npz", (256, 256), "relu")
    goal = np.asarray(config.fixed_goal)
    with Emulator.for_config(config) as emu, Driver(config, emu.path) as drv:
        safety = Safety(config, drv.ticks)
        target = safety.check_pose(config.reset_pose)

        def step():
            q = drv.read_positions()
            x = observation.build("goal", q, goal)
            drv.write_goal(safety.command(target, policy.act(x)).target)

        lines.append(
            f"| one step's work vs emulator (256x256) | {per_call_us(step, 200, 5):.0f} µs |"
        )
        lines.append(
            f"| of which NumPy FK `end_effector`, one call (2 per step) | "
            f"{per_call_us(lambda: end_effector(target)):.0f} µs |"
        )

    shipped = RobotConfig()
    with Emulator.for_config(shipped) as emu:
        policy = make_policy(tmp / "p.npz", (256, 256), "relu", steps=args.steps)
        summary = Runner(shipped, policy, "fixed", emu.path, out=lambda s: None).run(1)
    mean, worst = summary["control_period_mean"] * 1e3, summary["control_period_max"] * 1e3
    error = summary["control_rate_error"] * 100
    lines.append(
        f"| 10 Hz loop vs emulator, {args.steps} steps: mean period | "
        f"{mean:.2f} ms (rate error {error:.2f} %, longest period {worst:.2f} ms) |"
    )
    section = "\n".join(
        [
            "",
            "## Robot PC (CPU)",
            "",
            f"Machine: {args.machine}. NumPy {np.__version__}, dynamixel-sdk protocol 1.0 over the",
            "pty servo emulator (`hardware/emulator.py`); `python bench/policy_inference.py`.",
            "",
            "| measure | result |",
            "|---|---|",
            *lines,
            "",
        ]
    )
    print(section)
    if args.append:
        with open(args.append, "a") as f:
            f.write(section)


if __name__ == "__main__":
    main()
