"""Kill and fault test of the robot runner: every catchable signal at a random time, and every
fault of the line, leave torque off as read on the bus, or the runner says it could not.

Each run starts ``mjx-reach-robot run`` as its own process against an in-process servo
emulator, waits for the run's first packet on the bus (from then on the runner's signal
guard is in place) or, in three runs of four, for its first torque-on write, sleeps a random
time (open, configure, reset and episodes all get hit),
then sends one random signal of ``hardware.exits.SIGNALS`` (or SIGINT twice, a double
Ctrl-C). Torque off is checked on the emulator's own record of the bus, not on anything the
runner says: after the process ended, the last torque-enable write it sent must be 0 and
every emulated servo must have torque 0; the exit status must be 128 + the signal.

Fault runs (``fault_runs``): the same runner process, and once torque is on and a few steps
went out, one fault of the line from ``FAULTS`` (the link dropped and back, the port gone for
good, a babbling line, late or lost replies, a servo gone, a second runner on the port). What
it reports is the emulator's torque state after the process ended, the runner's claim (its
last stderr line: "torque is off (read back ...)" or "TORQUE MAY BE ON ...") and whether
the two agree: a claim of off needs every servo off on the bus, and torque left on the bus
needs the loud message with exit 5.

    python bench/robot_kills.py --runs 100 [--seed 0]    # prints one line per run + a total
    python bench/robot_kills.py --faults                 # one line per fault + a total

``tests/test_hardware_kills.py`` runs 20 kill runs and every fault in the suite.
"""

from __future__ import annotations

import argparse
import math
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
from train.common import PolicyExport  # noqa: E402
from train.export import export_policy  # noqa: E402

# Loose bus timing so a loaded 2-core machine does not turn a late reply into a comm fault
# before the signal arrives: 202 ms packet timeout, 2 tries, inside the 1 s period.
TOML = "[bus]\nlatency_timer_ms = 100.0\n[control]\nrate_hz = 1.0\nmoving_speed = 5.0\n"
CONFIG = RobotConfig(latency_timer_ms=100.0, rate_hz=1.0, moving_speed=5.0)
DOUBLE_CTRL_C = "SIGINT x2"
MID_MOTION = 0.75
"""Share of ``kill_runs`` timed from the first torque-on write; the rest from the first packet
(open, configure and reset get hit too)."""
TORQUE_ENABLE = widowx.CONTROL_TABLE["torque_enable"][0]
LOSSY_TOML = (
    "[bus]\nlatency_timer_ms = 40.0\nretries = 3\n[control]\nrate_hz = 2.5\nmoving_speed = 5.0\n"
    "rate_window = 10\nrate_tolerance = 5.0\n"
)
"""2.5 Hz with an 82 ms packet timeout (a packet's 4 tries fit the 400 ms period). A reply
lost in two fails one try in eight, far over the default ``bus.loss_tolerance`` of 5 %, whatever
the machine's timing; the rate check is set wide so that the loss check, not a loaded machine's
schedule, is what stops the run. Three retries: with one, a reply the loaded machine's emulator
sent late (past the timeout) next to a lost one used up the packet's tries, and the run could end
as a comm fault (exit 1) before the loss window filled (seen once in the full suite: 2 pytest
processes beside two training runs on 2 cores); now that takes two late replies in one packet's
tries."""
PATIENT_TOML = TOML.replace("[control]", "shutdown_timeout = 8.0\n[control]")
"""A read-back that outlasts a 3 s babble by far, however late the fault comes."""
DEAF_TOML = TOML.replace("[control]", "retries = 3\n[control]")
"""For the faults nothing gets through (the port gone, a line that only babbles), whose outcome
no retry changes: three retries, so that a reply the loaded machine's emulator sent late before
the fault cannot end the run first (seen once in the full suite beside two training runs on
2 cores: "port gone for good" ended as a comm fault, exit 1, torque read back off)."""
FAULTS = {
    "link dropped, back after 0.3 s": (lambda emu: emu.drop(down_for=0.3), TOML),
    "port gone for good": (lambda emu: emu.drop(down_for=math.inf), DEAF_TOML),
    "babbling line": (lambda emu: emu.babble(), DEAF_TOML),
    "babbling line for 3 s": (lambda emu: emu.babble(3.0), PATIENT_TOML),
    "replies of servo 2 0.5 s late": (lambda emu: emu.inject(2, "latency", delay=0.5), TOML),
    "servo 4 gone": (lambda emu: emu.inject(4, "missing"), TOML),
    "one reply in 2 of servo 3 lost": (lambda emu: emu.inject(3, "timeout", every=2), LOSSY_TOML),
}
"""Fault name -> (what the emulator does once torque is on, the robot TOML of the run)."""
SECOND_RUNNER = "second runner on the port"


def write_policy(path: Path, steps: int = 20) -> Path:
    """A small random tanh policy for the fixed goal (what it does does not matter here)."""
    rng = np.random.default_rng(0)
    layers = [(rng.normal(0, 0.3, (15, 8)), np.zeros(8)), (rng.normal(0, 0.3, (8, 6)), np.zeros(6))]
    exported = PolicyExport(layers, np.zeros(15), np.ones(15), False, "tanh", "tanh")
    env = {"obs": "goal", "episode_length": steps, "termination": False}
    return export_policy(
        path, exported, algorithm="ppo", seed=0, env_name="WidowxReach-Fixed-v0", env_kwargs=env
    )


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


def _command(policy: Path, toml: Path, port: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "hardware.cli",
        "run",
        str(policy),
        "--config",
        str(toml),
        "--port",
        port,
        "--goal",
        "fixed",
        "--episodes",
        "1000",
    ]


def _start(policy: Path, toml: Path, port: str) -> subprocess.Popen:
    cmd = _command(policy, toml, port)
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _wait_for(emu: Emulator, proc: subprocess.Popen, since: int, after: str) -> None:
    deadline = time.monotonic() + 60
    while not _started(emu, since, after) and proc.poll() is None:
        if time.monotonic() > deadline:
            proc.kill()
            raise RuntimeError(f"the runner sent no {after} to the bus within 60 s")
        time.sleep(0.001)


def _finish(proc: subprocess.Popen, timeout: float = 60) -> str:
    """Wait for the runner to end; its stderr."""
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    time.sleep(0.05)  # the emulator thread handles the last broadcast
    return err.decode(errors="replace").strip()


def kill_run(
    emu: Emulator, policy: Path, toml: Path, sig, delay: float, after: str = "packet"
) -> dict:
    """One run killed by ``sig`` (a signal or DOUBLE_CTRL_C) ``delay`` s after its first packet
    (``after="packet"``) or after its first torque-on write (``"torque"``: killed mid-motion
    however slowly a loaded machine gets there)."""
    since = len(emu.received)
    proc = _start(policy, toml, emu.path)
    _wait_for(emu, proc, since, after)
    time.sleep(delay)
    if sig == DOUBLE_CTRL_C:
        proc.send_signal(signal.SIGINT)
        time.sleep(random.uniform(0.0, 0.01))
        proc.send_signal(signal.SIGINT)
        expected = exits.SIGNAL_BASE + signal.SIGINT
    else:
        proc.send_signal(sig)
        expected = exits.SIGNAL_BASE + sig
    err = _finish(proc, 30)
    writes = torque_writes(emu, since)
    return {
        "signal": sig if sig == DOUBLE_CTRL_C else signal.Signals(sig).name,
        "after": after,
        "delay": delay,
        "exit": proc.returncode,
        "expected_exit": expected,
        "torque_was_on": 1 in writes,
        "torque_off": (not writes or writes[-1] == 0) and not any(emu.torque().values()),
        "stderr": err.splitlines()[-1:],
    }


def claim(stderr: str) -> str:
    """What the runner's last line says about torque: "off", "may be on" or "nothing"."""
    last = stderr.splitlines()[-1] if stderr else ""
    if "TORQUE MAY BE ON" in last:
        return "may be on"
    if "torque is off (read back on" in last:
        return "off"
    return "nothing"


def _verdict(name: str, code: int, err: str, bus: dict) -> dict:
    said = claim(err)
    off = not any(bus.values())
    return {
        "fault": name,
        "exit": code,
        "claim": said,
        "bus_torque": bus,
        "torque_off": off,
        # a claim of off must be true on the bus; torque on the bus needs the loud exit 5
        "consistent": (said == "off" and off) or (said == "may be on" and code == 5),
        "stderr": err.splitlines()[-1:],
    }


def fault_run(name: str, policy: Path, tmp: Path, steps: int = 3) -> dict:
    """One runner process on a fresh emulator, hit by fault ``name`` once torque is on and
    ``steps`` step commands went out; the torque state is read from the emulator."""
    action, toml_text = FAULTS[name]
    toml = tmp / "fault.toml"
    toml.write_text(toml_text)
    with Emulator.for_config(CONFIG, transport="socket") as emu:
        proc = _start(policy, toml, emu.path)
        _wait_for(emu, proc, 0, "torque")
        deadline = time.monotonic() + 60
        while len(emu.goal_writes()) <= steps and proc.poll() is None:
            if time.monotonic() > deadline:
                proc.kill()
                raise RuntimeError("the runner sent no step commands within 60 s")
            time.sleep(0.002)
        action(emu)
        err = _finish(proc)
        emu.quiet()
        return _verdict(name, proc.returncode, err, emu.torque())


def second_runner_run(policy: Path, tmp: Path) -> dict:
    """A run holds the port; a second ``run`` on it must be refused (exit 2) naming the
    holder's pid and send nothing; then the holder is stopped with SIGTERM."""
    toml = tmp / "fault.toml"
    toml.write_text(TOML)
    with Emulator.for_config(CONFIG, transport="socket") as emu:
        first = _start(policy, toml, emu.path)
        _wait_for(emu, first, 0, "torque")
        connections = emu.connections
        second = subprocess.run(
            _command(policy, toml, emu.path), cwd=ROOT, capture_output=True, timeout=60
        )
        refused = second.returncode == 2 and f"pid {first.pid}" in second.stderr.decode()
        untouched = emu.connections == connections
        first.send_signal(signal.SIGTERM)
        err = _finish(first)
        result = _verdict(SECOND_RUNNER, first.returncode, err, emu.torque())
        result["second_exit"] = second.returncode
        result["second_refused"] = refused and untouched
        return result


def fault_runs(out=None) -> list[dict]:
    """Every fault of ``FAULTS`` and the second runner, one fresh emulator each."""
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        policy = write_policy(Path(tmp) / "p.npz", steps=100)
        for name in FAULTS:
            results.append(fault_run(name, policy, Path(tmp)))
            if out is not None:
                out(str(results[-1]))
        results.append(second_runner_run(policy, Path(tmp)))
        if out is not None:
            out(str(results[-1]))
    return results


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
    parser.add_argument("--faults", action="store_true", help="the fault runs instead")
    args = parser.parse_args()
    if args.faults:
        results = fault_runs(out=print)
        good = sum(r["consistent"] for r in results)
        off = sum(r["torque_off"] for r in results)
        print(
            f"claim matches the bus in {good}/{len(results)} fault runs; torque off on the "
            f"bus after {off}/{len(results)}"
        )
        sys.exit(0 if good == len(results) else 1)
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
