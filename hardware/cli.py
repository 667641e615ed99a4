"""``mjx-reach-robot``: run a policy file on the WidowX MKII, stop the arm, or emulate the bus.

    mjx-reach-robot run POLICY [--config ROBOT.toml] [--port PORT] --goal fixed|random
                    [--episodes 20] [--log DIR] [--seed 0]
    mjx-reach-robot stop [--config ROBOT.toml] [--port PORT]
    mjx-reach-robot emulate [--config ROBOT.toml] [--at reset|center] [--socket]

Each cause of exit has its own status (``hardware.exits.CODES``, printed by ``--help``).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time

from hardware import exits
from hardware.config import ConfigError, load_config
from hardware.driver import Driver, DriverError
from hardware.emulator import Emulator
from hardware.policy import PolicyFileError, load_policy
from hardware.runner import GOALS, RunFailed, Runner, SafetyStop

KILL_9 = """\
kill -9 (or a hard crash) cannot be caught: the servos keep their last goal position with
torque on. Run `mjx-reach-robot stop --port PORT` from another shell (it broadcasts torque
off and reads every servo back), or switch off the arm's 12 V supply."""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mjx-reach-robot",
        description=__doc__.split("\n")[0],
        epilog=f"exit status of run:\n{exits.describe()}\n\n{KILL_9}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="evaluate a policy file on the arm (Env3/Env4)")
    run.add_argument("policy", help="exported policy file (.npz)")
    run.add_argument("--config", help="robot TOML (default: hardware/widowx_mk2.toml values)")
    run.add_argument("--port", help="serial port, overrides bus.port (e.g. /dev/ttyUSB0)")
    run.add_argument("--goal", choices=GOALS, required=True, help="Env3 fixed or Env4 random")
    run.add_argument("--episodes", type=int, default=20)
    run.add_argument("--log", help="directory for per-episode CSV logs and metrics.json")
    run.add_argument("--seed", type=int, default=0, help="seed of the random goals")
    stop = sub.add_parser("stop", help="turn torque off on every servo (from another shell)")
    stop.add_argument("--config", help="robot TOML giving the servo IDs")
    stop.add_argument("--port", help="serial port, overrides bus.port")
    emu = sub.add_parser("emulate", help="serve an emulated servo bus on a pseudo terminal")
    emu.add_argument("--config", help="robot TOML giving the servo IDs and models")
    emu.add_argument(
        "--at",
        choices=("reset", "center"),
        default="reset",
        help="where the emulated arm starts (default: the reset pose)",
    )
    emu.add_argument(
        "--socket",
        action="store_true",
        help="serve on socket://127.0.0.1:PORT instead of a pty (no kernel tty worker delays)",
    )
    return parser


def _say(text: str) -> None:
    """One line on stderr; a closed terminal (SIGHUP, a broken pipe) must not raise here."""
    try:
        print(text, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        config = load_config(args.config)
        if args.command == "emulate":
            return _emulate(config, args.at, "socket" if args.socket else "pty")
        if args.port:
            config = config.with_overrides(port=args.port)
        if args.command == "stop":
            return _stop(config)
        if args.episodes < 1:
            raise ConfigError("--episodes must be at least 1")
        policy = load_policy(args.policy)
        runner = Runner(config, policy, args.goal, log_dir=args.log, seed=args.seed, final=True)
    except (ConfigError, PolicyFileError) as exc:
        _say(f"error: refused (nothing was sent to the arm): {exc}")
        return exits.REFUSED
    try:
        runner.run(args.episodes)
    except SafetyStop as exc:
        _say(f"error: {exc}")
        return exits.SAFETY_STOP
    except RunFailed as exc:
        _say(f"error: {exc}")
        return exits.FAULT
    except exits.Stopped as exc:
        _say(f"interrupted: {exc}, torque is off")
        return exc.exit_code
    except KeyboardInterrupt:  # SIGINT outside the runner's guard (not the main thread)
        _say("interrupted: torque is off")
        return exits.SIGNAL_BASE + signal.SIGINT
    except Exception as exc:  # noqa: BLE001 - a bug: one line, torque already off
        _say(f"error: internal error, torque is off: {type(exc).__name__}: {exc}")
        return exits.INTERNAL
    return exits.OK


def _stop(config) -> int:
    """Broadcast torque off and say which servos confirmed it."""
    try:
        state = Driver(config).stop_all()
    except DriverError as exc:
        _say(f"error: {exc}")
        return exits.FAULT
    on = [i for i, v in state.items() if v == 1]
    silent = [i for i, v in state.items() if v is None]
    if on or silent:
        _say(
            f"error: torque off was sent on {config.port}; still on: {on or 'none'}, "
            f"no answer: {silent or 'none'}: switch off the arm's 12 V supply"
        )
        return exits.FAULT
    _say(f"torque is off on servos {sorted(state)} ({config.port})")
    return exits.OK


def _emulate(config, at: str, transport: str) -> int:
    """Serve the emulated bus until Ctrl-C or SIGTERM."""
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    with Emulator.for_config(config, at, transport) as emu:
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
