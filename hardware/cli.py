"""``mjx-reach-robot``: run a policy file on the WidowX MKII, stop the arm, or emulate the bus.

    mjx-reach-robot run POLICY [--config ROBOT.toml] [--port PORT] --goal fixed|random
                    [--episodes 20] [--log DIR] [--seed 0]
    mjx-reach-robot stop [--config ROBOT.toml] [--port PORT] [--force]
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
from hardware.driver import Driver, PortBusy
from hardware.emulator import Emulator
from hardware.policy import PolicyFileError, load_policy
from hardware.runner import GOALS, RunFailed, Runner, SafetyStop

KILL_9 = """\
kill -9 (or a hard crash) cannot be caught: the servos keep their last goal position with
torque on. Run `mjx-reach-robot stop --port PORT` from another shell (it broadcasts torque
off and reads every servo back; exit 0 when all read off, 5 when it could not verify), or
switch off the arm's 12 V supply. While a run holds the port, `stop` is refused with its pid
(exit 2); `stop --force` broadcasts anyway."""
MAX_EPISODES = 100_000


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
    stop.add_argument(
        "--force",
        action="store_true",
        help="broadcast even while a run holds the port (its lock names the pid)",
    )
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


def _refuse(text) -> int:
    _say(f"error: refused (nothing was sent to the arm): {text}")
    return exits.REFUSED


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        config = load_config(args.config)
        if args.command == "emulate":
            return _emulate(config, args.at, "socket" if args.socket else "pty")
        if args.port is not None:
            config = config.with_overrides(port=args.port)
        if args.command == "stop":
            return _stop(config, args.force)
        if not 1 <= args.episodes <= MAX_EPISODES:
            raise ConfigError(f"--episodes = {args.episodes} must lie in 1..{MAX_EPISODES}")
        if args.seed < 0:
            raise ConfigError(f"--seed = {args.seed} must be a whole number >= 0")
        policy = load_policy(args.policy)
        runner = Runner(config, policy, args.goal, log_dir=args.log, seed=args.seed, final=True)
    except (ConfigError, PolicyFileError) as exc:
        return _refuse(exc)
    except Exception as exc:  # noqa: BLE001 - a bug before the port was opened: one line
        _say(f"error: internal error before the port was opened (nothing was sent): {exc!r}")
        return exits.INTERNAL
    return _run(runner, args.episodes)


def _run(runner: Runner, episodes: int) -> int:
    """Run, then say why it ended and what the torque read-back found; the exit status is
    the cause's, or ``TORQUE_UNKNOWN`` whenever the read-back could not confirm torque off."""
    try:
        runner.run(episodes)
        code, text = exits.OK, "done"
    except (ConfigError, PortBusy) as exc:
        return _refuse(exc)
    except SafetyStop as exc:
        code, text = exits.SAFETY_STOP, f"error: {exc}"
    except RunFailed as exc:
        code, text = exits.FAULT, f"error: {exc}"
    except exits.Stopped as exc:
        code, text = exc.exit_code, f"interrupted: {exc}"
    except KeyboardInterrupt:  # SIGINT outside the runner's guard (not the main thread)
        code, text = exits.SIGNAL_BASE + signal.SIGINT, "interrupted"
    except Exception as exc:  # noqa: BLE001 - a bug: one line, torque already off
        code, text = exits.INTERNAL, f"error: internal error: {type(exc).__name__}: {exc}"
    torque = runner.torque
    said = torque is not None and torque.describe() in text
    if torque is not None and not said:
        text = f"{text}, {torque.describe()}"
    if torque is None or not torque.safe:
        _say(text if torque is not None else f"{text}; {exits.MAY_BE_ON}")
        return exits.TORQUE_UNKNOWN
    _say(text)
    return code


def _stop(config, force: bool) -> int:
    """Broadcast torque off and report what every servo reads back."""
    try:
        state = Driver(config, exclusive=not force).stop_all()
    except PortBusy as exc:
        return _refuse(exc)
    if state.verified:
        _say(f"{state.describe()} on {config.port}")
        return exits.OK
    _say(f"error: torque off was broadcast on {config.port}; {state.describe()}")
    return exits.TORQUE_UNKNOWN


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
