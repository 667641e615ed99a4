"""``mjx-reach-robot``: run a policy file on the WidowX MKII, or start the servo emulator.

    mjx-reach-robot run POLICY [--config ROBOT.toml] [--port PORT] --goal fixed|random
                    [--episodes 20] [--log DIR] [--seed 0]
    mjx-reach-robot emulate [--config ROBOT.toml] [--at reset|center]

Exit status: 0 done, 1 stopped on a fault (torque off), 2 refused (config or policy file),
130 interrupted (torque off).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time

from hardware.config import ConfigError, load_config
from hardware.emulator import Emulator
from hardware.policy import PolicyFileError, load_policy
from hardware.runner import GOALS, RunFailed, Runner, Stopped


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="mjx-reach-robot", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="evaluate a policy file on the arm (Env3/Env4)")
    run.add_argument("policy", help="exported policy file (.npz)")
    run.add_argument("--config", help="robot TOML (default: hardware/widowx_mk2.toml values)")
    run.add_argument("--port", help="serial port, overrides bus.port (e.g. /dev/ttyUSB0)")
    run.add_argument("--goal", choices=GOALS, required=True, help="Env3 fixed or Env4 random")
    run.add_argument("--episodes", type=int, default=20)
    run.add_argument("--log", help="directory for per-episode CSV logs and metrics.json")
    run.add_argument("--seed", type=int, default=0, help="seed of the random goals")
    emu = sub.add_parser("emulate", help="serve an emulated servo bus on a pseudo terminal")
    emu.add_argument("--config", help="robot TOML giving the servo IDs and models")
    emu.add_argument(
        "--at",
        choices=("reset", "center"),
        default="reset",
        help="where the emulated arm starts (default: the reset pose)",
    )
    return parser


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        config = load_config(args.config)
        if args.command == "emulate":
            return _emulate(config, args.at)
        if args.port:
            config = config.with_overrides(port=args.port)
        if args.episodes < 1:
            raise ConfigError("--episodes must be at least 1")
        policy = load_policy(args.policy)
        runner = Runner(config, policy, args.goal, log_dir=args.log, seed=args.seed)
    except (ConfigError, PolicyFileError) as exc:
        print(f"refused (nothing was sent to the arm): {exc}", file=sys.stderr)
        return 2
    try:
        runner.run(args.episodes)
    except RunFailed as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except (KeyboardInterrupt, Stopped):
        print("interrupted: torque is off", file=sys.stderr)
        return 130
    return 0


def _emulate(config, at: str) -> int:
    """Serve the emulated bus until Ctrl-C or SIGTERM."""
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    with Emulator.for_config(config, at) as emu:
        ids = ", ".join(f"{s.id}:{s.model}" for s in config.servos)
        print(emu.path, flush=True)
        print(
            f"emulating servos {ids} at the {at} pose; run with --port {emu.path}; Ctrl-C stops",
            file=sys.stderr,
            flush=True,
        )
        try:
            while not done.wait(0.2):
                time.sleep(0)
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
