"""Kill test of the robot runner: every catchable signal, at a random time, leaves torque off.

Each run starts ``mjx-reach-robot run`` as its own process against an in-process servo
emulator, waits for the run's first packet on the bus (from then on the runner's signal
guard is in place) or, in three runs of four, for its first torque-on write, sleeps a random
time (open, configure, reset and episodes all get hit),
then sends one random signal of ``hardware.exits.SIGNALS`` (or SIGINT twice, a double
Ctrl-C). Torque off is checked on the emulator's own record of the bus, not on anything the
runner says: after the process ended, the last torque-enable write it sent must be 0 and
every emulated servo must have torque 0; the exit status must be 128 + the signal.

    python bench/robot_kills.py --runs 100 [--seed 0]    # prints one line per run + a total

``tests/test_hardware_kills.py`` runs 20 of these in the suite.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hardware import exits, widowx  # noqa: E402
from hardware.config import RobotConfig  # noqa: E402
from hardware.emulator import Emulator  # noqa: E402
from hardware.policy import save_policy  # noqa: E402

# Loose bus timing so a loaded 2-core machine does not turn a late reply into a comm fault
# before the signal arrives: 202 ms packet timeout, 2 tries, inside the 1 s period.
TOML = "[bus]\nlatency_timer_ms = 100.0\n[control]\nrate_hz = 1.0\nmoving_speed = 5.0\n"
CONFIG = RobotConfig(latency_timer_ms=100.0, rate_hz=1.0, moving_speed=5.0)
DOUBLE_CTRL_C = "SIGINT x2"
MID_MOTION = 0.75
"""Share of ``kill_runs`` timed from the first torque-on write; the rest from the first packet
(open, configure and reset get hit too)."""
TORQUE_ENABLE = widowx.CONTROL_TABLE["torque_enable"][0]


def write_policy(path: Path, steps: int = 20) -> Path:
    """A small random tanh policy for the fixed goal (what it does does not matter here)."""
    rng = np.random.default_rng(0)
    layers = [(rng.normal(0, 0.3, (15, 8)), np.zeros(8)), (rng.normal(0, 0.3, (8, 6)), np.zeros(6))]
    meta = {
        "activation": "tanh",
        "squash": "tanh",
        "obs_layout": "goal",
        "obs_norm": {"enabled": False, "eps": 1e-8, "clip": 10.0},
        "env": {
            "name": "WidowxReach-Fixed-v0",
            "goal": "fixed",
            "episode_length": steps,
            "termination": False,
        },
        "algorithm": "ppo",
    }
    return save_policy(path, layers, np.zeros(15), np.ones(15), meta)


def torque_writes(emu: Emulator, since: int) -> list[int]:
    """Torque-enable values written (to one ID or broadcast) in the bus record after ``since``."""
    received = list(emu.received)[since:]
    return [r.params[1] for r in received if r.instruction == 3 and r.params[:1] == bytes([24])]


def _started(emu: Emulator, since: int, after: str) -> bool:
    """Whether the run has reached ``after`` ("packet" or "torque") since bus record ``since``."""
    if after == "torque":
        return 1 in torque_writes(emu, since)
    if after == "packet":
        return len(emu.received) > since
    raise ValueError(f"after={after!r}: use 'packet' or 'torque'")


def kill_run(
    emu: Emulator, policy: Path, toml: Path, sig, delay: float, after: str = "packet"
) -> dict:
    """One run killed by ``sig`` (a signal or DOUBLE_CTRL_C) ``delay`` s after its first packet
    (``after="packet"``) or after its first torque-on write (``"torque"``: killed mid-motion
    however slowly a loaded machine gets there)."""
    since = len(emu.received)
    cmd = [
        sys.executable,
        "-m",
        "hardware.cli",
        "run",
        str(policy),
        "--config",
        str(toml),
        "--port",
        emu.path,
        "--goal",
        "fixed",
        "--episodes",
        "1000",
    ]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while not _started(emu, since, after) and proc.poll() is None:
        if time.monotonic() > deadline:
            proc.kill()
            raise RuntimeError(f"the runner sent no {after} to the bus within 60 s")
        time.sleep(0.001)
    time.sleep(delay)
    if sig == DOUBLE_CTRL_C:
        proc.send_signal(signal.SIGINT)
        time.sleep(random.uniform(0.0, 0.01))
        proc.send_signal(signal.SIGINT)
        expected = exits.SIGNAL_BASE + signal.SIGINT
    else:
        proc.send_signal(sig)
        expected = exits.SIGNAL_BASE + sig
    try:
        _, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    time.sleep(0.02)  # the emulator thread handles the last broadcast
    writes = torque_writes(emu, since)
    return {
        "signal": sig if sig == DOUBLE_CTRL_C else signal.Signals(sig).name,
        "after": after,
        "delay": delay,
        "exit": proc.returncode,
        "expected_exit": expected,
        "torque_was_on": 1 in writes,
        "torque_off": (not writes or writes[-1] == 0) and not any(emu.torque().values()),
        "stderr": err.decode(errors="replace").strip().splitlines()[-1:],
    }


def kill_runs(runs: int, seed: int = 0, max_delay: float = 0.8, out=None) -> list[dict]:
    """``runs`` kill runs with signals and delays drawn from ``seed``; one dict per run."""
    rng = random.Random(seed)
    choices = [*exits.SIGNALS, DOUBLE_CTRL_C]
    results = []
    with (
        tempfile.TemporaryDirectory() as tmp,
        Emulator.for_config(CONFIG, transport="socket") as emu,
    ):
        policy = write_policy(Path(tmp) / "p.npz")
        toml = Path(tmp) / "robot.toml"
        toml.write_text(TOML)
        for i in range(runs):
            after = "torque" if rng.random() < MID_MOTION else "packet"
            sig, delay = rng.choice(choices), rng.uniform(0, max_delay)
            result = kill_run(emu, policy, toml, sig, delay, after)
            results.append(result)
            if out is not None:
                out(f"{i:3d} {result}")
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    results = kill_runs(args.runs, args.seed, out=print)
    off = sum(r["torque_off"] for r in results)
    on = sum(r["torque_was_on"] for r in results)
    codes = sum(r["exit"] == r["expected_exit"] for r in results)
    print(
        f"torque off after {off}/{len(results)} runs ({on} killed with torque on); "
        f"exit status 128+signal in {codes}/{len(results)}"
    )
    sys.exit(0 if off == codes == len(results) else 1)


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    main()
