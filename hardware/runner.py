"""Env3/Env4 on the real arm: the robot-PC control loop (docs/reference.md#robot-pc) and its
metrics (docs/reference.md#metrics).

Every step: read present positions -> observation (``hardware.observation``) -> ``policy.act``
-> scale by the action bounds -> ``Safety`` -> one sync write of goal positions -> sleep until
the next period of a monotonic clock (deadlines are absolute, so the rate holds without drift).

Before the port is opened: the policy file is checked against the robot config and the goal
mode, run on a spread of observations across the joint ranges and goal region (every action
must be finite) and timed (its forward pass must fit ``control.policy_budget`` of the period),
and the log directory is created and test-written. Then the port is taken (lock file and
exclusive open: one runner per port).

Torque goes off on every way out: normal exit, every catchable terminating signal
(``hardware.exits.SIGNALS``, via ``SignalGuard``), a comm error after the driver's retries,
an alarm bit or over-temperature, the step watchdog, a control rate off by more than
``control.rate_tolerance``, a bus losing more than ``bus.loss_tolerance`` of its packet tries,
any other exception, and interpreter exit (the driver registers its torque-off with
``atexit`` while the port is open). Each way out reads torque enable back from every servo
(``Driver.verify_torque_off``); ``Runner.torque`` holds what was read, and the messages say
it ("torque is off (read back on 6/6 servos)" or "TORQUE MAY BE ON: ...").
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import threading
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hardware import observation, widowx
from hardware.config import ConfigError, RobotConfig
from hardware.driver import SYNC_WRITE, Driver, DriverError, PortBusy, TorqueState
from hardware.exits import SignalGuard, Stopped  # noqa: F401 - Stopped: re-exported
from hardware.kinematics import end_effector
from hardware.metrics import episode_metrics
from hardware.policy import Policy, PolicyFileError
from hardware.safety import Monitor, Safety, SafetyError, StopCondition

GOALS = ("fixed", "random")


PROBES = 64
"""Random observations (joints across their limits, goals across the goal region) the policy
must answer with finite actions before torque goes on; the reset pose is probed too."""
ROW_BYTES = 800
"""Upper estimate of one CSV row of an episode log, for the free-space check of --log."""


class RunFailed(RuntimeError):
    """The run ended on a fault after the torque-off read-back; ``torque`` is what it read."""

    def __init__(self, message: str, torque: TorqueState | None = None):
        super().__init__(message)
        self.torque = torque


class SafetyStop(RunFailed):
    """The run's own checks stopped it (positions, tracking, actions, control rate)."""


class LogError(RuntimeError):
    """An episode log or metrics.json could not be written."""


class StepWatchdog:
    """A thread that broadcasts torque off by itself when the control loop has not checked
    in (``kick``) for ``bound`` seconds of wall-clock time: a step stuck anywhere (the bus,
    the policy, the process) cannot leave the arm powered. The next ``kick`` then raises."""

    def __init__(self, bound: float, on_trip):
        self.bound, self.on_trip = bound, on_trip
        self.deadline: float | None = None
        self.tripped_at: float | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="step-watchdog", daemon=True)

    def start(self) -> StepWatchdog:
        self._thread.start()
        return self

    def kick(self) -> None:
        if self.tripped_at is not None:
            raise DriverError(
                f"the control loop did not check in for {self.bound:.2f} s (step watchdog; "
                "a stalled bus, policy or process): the watchdog thread broadcast torque off"
            )
        self.deadline = time.monotonic() + self.bound

    def stop(self) -> None:
        self.deadline = None
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(1.0)

    def _watch(self) -> None:
        while not self._stop.wait(min(0.005, self.bound / 10)):
            deadline = self.deadline
            if deadline is not None and time.monotonic() > deadline and self.tripped_at is None:
                self.tripped_at = time.monotonic()
                self.on_trip()


def check_policy(policy: Policy, config: RobotConfig, goal: str) -> dict:
    """Refuse a policy that does not fit this arm or goal mode, or whose forward pass at the
    reset pose is not finite (before the port is opened); returns its env settings."""
    env = policy.meta.get("env")
    if not isinstance(env, dict):
        raise PolicyFileError("the policy file's meta has no 'env' settings: re-export it")
    layout = policy.meta.get("obs_layout")
    if layout not in observation.LAYOUTS:
        raise PolicyFileError(f"unknown observation layout {layout!r} in the policy file")
    if policy.obs_size != observation.SIZES[layout]:
        raise PolicyFileError(
            f"the policy takes {policy.obs_size} inputs but the {layout!r} "
            f"layout has {observation.SIZES[layout]}"
        )
    if policy.action_size != len(widowx.ACTUATED):
        raise PolicyFileError(
            f"the policy outputs {policy.action_size} actions, the arm takes "
            f"{len(widowx.ACTUATED)} (5 joints + gripper)"
        )
    trained = env.get("goal")
    if trained not in GOALS:
        raise PolicyFileError(f"the policy's env has goal = {trained!r}, not one of {GOALS}")
    if trained != goal:
        raise PolicyFileError(
            f"the policy was trained on {env.get('name')!r} with a {trained} "
            f"goal; run it with --goal {trained}"
        )
    for key, mine in (
        ("action_bounds", config.action_bounds),
        ("target_low", config.target_low),
        ("target_high", config.target_high),
        ("goal_low", config.goal_low),
        ("goal_high", config.goal_high),
        ("fixed_goal", config.fixed_goal),
        ("reset_pose", config.reset_pose),
        ("workspace_low", config.workspace_low),
        ("workspace_high", config.workspace_high),
    ):
        if key in env and not np.allclose(env[key], mine, atol=1e-6):
            raise PolicyFileError(
                f"the policy was trained with {key} = {env[key]}, the robot "
                f"config has {list(mine)}: use the matching config or policy"
            )
    scale = env.get("action_scale", 1.0)
    if not 0.0 < scale <= 1.0:
        raise PolicyFileError(f"the policy's action_scale = {scale} must lie in (0, 1]")
    return env


def probes(config: RobotConfig, layout: str, goal: str, n: int = PROBES):
    """(joints, goal, observation) at the reset pose, then at ``n`` random joint vectors
    across the target limits with goals across the goal region (the fixed goal for Env3)."""
    rng = np.random.default_rng(0)
    joints = [np.asarray(config.reset_pose)]
    joints += list(rng.uniform(config.target_low, config.target_high, (n, 6)))
    for i, q in enumerate(joints):
        g = np.asarray(
            config.fixed_goal
            if goal == "fixed" or i == 0
            else rng.uniform(config.goal_low, config.goal_high)
        )
        yield q, g, observation.policy_input(layout, observation.build(layout, q, g))


def probe_policy(policy: Policy, config: RobotConfig, goal: str, clock=time.monotonic) -> float:
    """Refuse a policy that gives a non-finite or misshapen action anywhere in the probe set,
    or whose forward pass (median over the probes, on the loop's ``clock``) takes more than
    ``control.policy_budget`` of the control period; returns that median in seconds."""
    budget = config.policy_budget * config.control_dt
    times = []
    for q, g, obs in probes(config, policy.meta["obs_layout"], goal):
        start = clock()
        with np.errstate(all="ignore"):
            action = np.asarray(policy.act(obs))
        times.append(clock() - start)
        if action.shape != (len(widowx.ACTUATED),) or not np.all(np.isfinite(action)):
            where = "the reset pose" if len(times) == 1 else f"joints {np.round(q, 3).tolist()}"
            raise PolicyFileError(
                f"the policy's test action at {where} (goal {np.round(g, 3).tolist()}) is "
                f"{np.round(action, 4).tolist()}, not 6 finite values: the weights or "
                "statistics are broken, re-export the policy"
            )
        if len(times) >= 3 and float(np.median(times)) > budget:
            break  # a policy that slow need not be run 65 times to be refused
    median = float(np.median(times))
    if median > budget:
        raise PolicyFileError(
            f"the policy's forward pass takes {median * 1e3:.1f} ms (median of {len(times)}), "
            f"more than control.policy_budget = {config.policy_budget:g} of the "
            f"{config.control_dt * 1e3:.0f} ms control period: use a smaller network or a "
            "faster robot PC, or lower control.rate_hz"
        )
    return median


@dataclass
class Episode:
    """What one episode produced: distances after each action, rewards, timing."""

    goal: np.ndarray
    distances: list[float] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    step_times: list[float] = field(default_factory=list)
    rejected: int = 0
    late: int = 0  # steps that started a period or more late (the schedule was moved)


def metrics(episodes: list[Episode], control_dt: float) -> dict:
    """The study's metrics (``hardware.metrics``, shared with the simulator) plus loop timing.

    Episodes may differ in length (early stop at 0.5 mm); a radius no episode reached has a
    reach time of None.
    """
    steps = max(len(e.distances) for e in episodes)
    distances = np.array(
        [e.distances + [e.distances[-1]] * (steps - len(e.distances)) for e in episodes]
    )
    lengths = np.array([len(e.distances) for e in episodes])
    returns = np.array([sum(e.rewards) for e in episodes])
    out = {
        k: (None if isinstance(v, float) and np.isnan(v) else v)
        for k, v in episode_metrics(distances, lengths, returns).items()
    }
    out["episodes"] = len(episodes)
    out["std_return"] = float(np.std(returns))
    out["workspace_rejections"] = int(sum(e.rejected for e in episodes))
    out["late_steps"] = int(sum(e.late for e in episodes))
    periods = np.concatenate([np.diff(e.step_times) for e in episodes] + [np.zeros(0)])
    if periods.size:
        out["control_rate_hz"] = float(1.0 / periods.mean())
        out["control_period_mean"] = float(periods.mean())
        out["control_period_max"] = float(periods.max())
        out["control_rate_error"] = float(abs(periods.mean() - control_dt) / control_dt)
    return out


def rate_error(step_times: list[float], window: int, control_dt: float) -> float | None:
    """Relative error of the mean period over the last ``window`` periods (None: too few)."""
    if len(step_times) <= window:
        return None
    mean = (step_times[-1] - step_times[-1 - window]) / window
    return abs(mean - control_dt) / control_dt


class LinkMonitor:
    """Failed packet tries over the last ``window`` control steps of an episode. A bus that
    loses more than ``bus.loss_tolerance`` of its tries is a bad cable, connector or servo
    even while every retry gets through and the control rate holds."""

    def __init__(self, driver: Driver, window: int, tolerance: float):
        self.driver, self.tolerance = driver, tolerance
        self.samples: deque = deque(maxlen=window + 1)

    def reset(self) -> None:
        self.samples.clear()

    def check(self) -> None:
        d = self.driver
        self.samples.append((d.tries, Counter(d.failed)))
        if len(self.samples) < self.samples.maxlen:
            return
        (tries_then, failed_then), (tries_now, failed_now) = self.samples[0], self.samples[-1]
        tries, failed = tries_now - tries_then, failed_now - failed_then
        lost = sum(failed.values())
        if tries == 0 or lost <= self.tolerance * tries:
            return
        names = {s.id: f"servo {s.id} ({s.dof})" for s in d.ticks.servos}
        names[SYNC_WRITE] = "the goal sync write"
        worst = ", ".join(f"{names.get(i, f'ID {i}')} {n}" for i, n in failed.most_common())
        culprit = failed.most_common(1)[0][0]
        where = f"servo {culprit}" if culprit in names and culprit != SYNC_WRITE else "the bus"
        raise StopCondition(
            f"{lost} of the {tries} packet tries of the last {self.samples.maxlen - 1} steps "
            f"failed ({lost / tries:.1%}; {worst}), more than bus.loss_tolerance = "
            f"{self.tolerance:g}: check the cable, connectors and power of {where}"
        )


class Runner:
    """Runs evaluation episodes of one policy on the arm (or the emulator)."""

    CSV_FIELDS = (
        ["episode", "step", "time"]
        + [f"q_{d}" for d in widowx.ACTUATED]
        + ["ee_x", "ee_y", "ee_z", "goal_x", "goal_y", "goal_z"]
        + [f"action_{d}" for d in widowx.ACTUATED]
        + [f"target_{d}" for d in widowx.ACTUATED]
        + ["rejected", "distance", "reward"]
    )

    def __init__(
        self,
        config: RobotConfig,
        policy: Policy,
        goal: str,
        port: str | None = None,
        log_dir=None,
        seed: int = 0,
        clock=time.monotonic,
        out=print,
        final: bool = False,
    ):
        """``final``: the run is the process's last act; see ``SignalGuard``."""
        if goal not in GOALS:
            raise ValueError(f"goal must be one of {GOALS}, not {goal!r}")
        self.env = check_policy(policy, config, goal)
        self.forward_time = probe_policy(policy, config, goal, clock)
        self.config, self.policy, self.goal_mode = config, policy, goal
        self.layout = policy.meta["obs_layout"]
        self.scale = float(self.env.get("action_scale", 1.0))
        self.steps = int(self.env.get("episode_length", widowx.EPISODE_STEPS))
        self.early_stop = bool(self.env.get("termination", True))
        self.driver = Driver(config, port)
        self.safety = Safety(config, self.driver.ticks)
        self.monitor = Monitor(config)
        self.link = LinkMonitor(self.driver, config.rate_window, config.loss_tolerance)
        self.log_dir = Path(log_dir) if log_dir is not None else None
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f"--seed must be a whole number >= 0, not {seed!r}")
        self.rng = np.random.default_rng(seed)
        self.clock, self.out, self.final = clock, out, final
        self.torque: TorqueState | None = None  # read back at the end of run()

    def check_log_dir(self, episodes: int) -> None:
        """Create the log directory and test-write it, and check the disk has room for the
        run's logs, before the port is opened (``ConfigError``: a refusal)."""
        if self.log_dir is None:
            return
        need = episodes * (self.steps + 1) * ROW_BYTES + 65536
        probe = self.log_dir / ".mjx-reach-robot-write-test"
        try:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            with open(probe, "wb") as f:
                f.write(b"\0" * 65536)
                f.flush()
                os.fsync(f.fileno())
            probe.unlink()
            free = shutil.disk_usage(self.log_dir).free
        except OSError as exc:
            try:
                probe.unlink(missing_ok=True)
            except OSError:
                pass
            raise ConfigError(
                f"--log {self.log_dir}: cannot create or write it ({exc.strerror or exc}): "
                "pick a writable directory with free space"
            ) from None
        if free < need:
            raise ConfigError(
                f"--log {self.log_dir}: {free / 1e6:.1f} MB free, the logs of {episodes} "
                f"episodes need about {need / 1e6:.1f} MB: free some space or log elsewhere"
            )

    def run(self, episodes: int) -> dict:
        """Open the bus, run ``episodes`` episodes and return (and log) the metrics.

        ``PortBusy`` (another run holds the port) and ``ConfigError`` (the log directory)
        are refusals: nothing was sent. ``RunFailed``/``SafetyStop`` carry the torque state
        read back; after any way out ``self.torque`` holds it.
        """
        self.check_log_dir(episodes)
        self.torque = None
        self.watchdog = StepWatchdog(self.config.step_timeout, self.driver.torque_off)
        with SignalGuard(self.final) as guard:
            try:
                self.watchdog.start()
                self.driver.open()
                self.driver.configure()
                self.reset_pose = self.safety.check_pose(self.config.reset_pose)
                self.watchdog.kick()
                self.driver.enable_torque()
                results = [self.episode(i) for i in range(episodes)]
            except PortBusy:
                raise
            except StopCondition as exc:
                torque = self._shutdown(guard)
                raise SafetyStop(f"safety stop, {torque.describe()}: {exc}", torque) from exc
            except (DriverError, SafetyError, LogError) as exc:
                torque = self._shutdown(guard)
                raise RunFailed(f"stopped on a fault, {torque.describe()}: {exc}", torque) from exc
            finally:  # every other way out, exceptions and signals included
                self._shutdown(guard)
        summary = metrics(results, self.config.control_dt)
        summary["packet_tries"] = self.driver.tries
        summary["failed_tries"] = {str(i): n for i, n in sorted(self.driver.failed.items()) if n}
        self.report(summary)
        return summary

    def _shutdown(self, guard: SignalGuard) -> TorqueState:
        """Torque off, read back, release the port; a signal cannot cut this short (one that
        lands before ``defer()`` raises after the shutdown has run)."""
        try:
            guard.defer()
        finally:
            if self.torque is None:
                self.watchdog.stop()
                self.torque = self.driver.close()
        return self.torque

    def goal(self) -> np.ndarray:
        if self.goal_mode == "fixed":
            return np.asarray(self.config.fixed_goal, dtype=np.float64)
        return self.rng.uniform(self.config.goal_low, self.config.goal_high)

    def move_to_reset(self) -> None:
        """Send the reset pose and wait (at the capped speed) until the arm is there."""
        c = self.config
        tolerance = np.array(
            [c.reset_tolerance] * len(widowx.ARM_JOINTS) + [c.gripper_reset_tolerance]
        )
        self.driver.write_goal(self.reset_pose)
        deadline = self.clock() + c.reset_timeout
        while True:
            self.watchdog.kick()
            q = self.driver.read_positions()
            self.monitor.plausible(q)
            error = np.abs(q - self.reset_pose)
            if np.all(error <= tolerance):
                return
            if self.clock() > deadline:
                raise DriverError(
                    f"the arm did not reach the reset pose within "
                    f"{c.reset_timeout} s (largest error {error.max():.3f}): check "
                    "for an obstacle or raise control.reset_timeout"
                )
            time.sleep(min(0.01, c.control_dt))

    def episode(self, index: int) -> Episode:
        """One episode: reset, then up to ``steps`` policy steps at the control rate."""
        self.move_to_reset()
        goal = self.goal()
        ep = Episode(goal)
        target = self.reset_pose
        dt = self.config.control_dt
        measured = self.config.step_reference == "measured"
        sent = None  # loop-clock time of the last command
        self.monitor.reset()
        self.link.reset()
        rows = []
        start = self.clock()
        for k in range(self.steps + 1):
            if sent is not None and start + k * dt < sent + dt / 2:
                # A stall made this step late: move the schedule a period past the last
                # command instead of running the missed steps back to back, which would send
                # commands faster than the arm follows them.
                start = sent + dt - k * dt
                ep.late += 1
            _sleep_until(self.clock, start + k * dt)
            self.watchdog.kick()
            now = self.clock()
            ep.step_times.append(now)
            error = rate_error(ep.step_times, self.config.rate_window, dt)
            if error is not None and error > self.config.rate_tolerance:
                window = self.config.rate_window
                hz = window / (ep.step_times[-1] - ep.step_times[-1 - window])
                raise StopCondition(
                    f"the control loop ran at {hz:.2f} Hz over the last {window} steps, "
                    f"{error:.1%} off the {self.config.rate_hz:g} Hz it must hold "
                    f"(control.rate_tolerance = {self.config.rate_tolerance:g}): a slow or "
                    "lossy bus, a loaded robot PC or a slow policy"
                )
            self.link.check()
            q = self.driver.read_positions()  # temperature and alarms come with it
            self.monitor.plausible(q)
            self.monitor.track(q, target)
            ee = end_effector(q)
            d = float(np.linalg.norm(ee - goal))
            row = {
                "episode": index,
                "step": k,
                "time": now - start,
                **_named("q", q),
                "ee_x": ee[0],
                "ee_y": ee[1],
                "ee_z": ee[2],
                "goal_x": goal[0],
                "goal_y": goal[1],
                "goal_z": goal[2],
                "distance": d,
            }
            if k > 0:
                ep.distances.append(d)
                ep.rewards.append(-(d**2))
                row["reward"] = -(d**2)
            reached = self.early_stop and k > 0 and d <= widowx.EARLY_STOP_DISTANCE
            done = k == self.steps or reached
            if not done:
                obs = observation.policy_input(
                    self.layout, observation.build(self.layout, q, goal, ee)
                )
                action = self.policy.act(obs)
                if not np.all(np.isfinite(action)):
                    raise StopCondition(
                        f"the policy output a non-finite action {action.tolist()} at step {k} "
                        f"of episode {index}: the policy file is broken, re-export it"
                    )
                base = self.driver.ticks.quantize(q) if measured else target
                cmd = self.safety.command(base, action, self.scale)
                self.driver.write_goal(cmd.target)
                sent = self.clock()
                target = cmd.target
                ep.rejected += cmd.rejected
                row.update(_named("action", action) | _named("target", target))
                row["rejected"] = int(cmd.rejected)
            rows.append(row)
            if done:
                break
        if self.log_dir is not None:
            path = self.log_dir / f"episode_{index:03d}.csv"
            try:
                self.log_dir.mkdir(parents=True, exist_ok=True)
                with open(path, "w", newline="") as f:
                    writer = csv.DictWriter(f, self.CSV_FIELDS)
                    writer.writeheader()
                    writer.writerows(rows)
            except OSError as exc:
                raise LogError(f"cannot write {path}: {exc.strerror or exc}") from exc
        self.out(
            f"episode {index}: final distance {ep.distances[-1] * 1000:.1f} mm, "
            f"return {sum(ep.rewards):.4f}"
        )
        return ep

    def report(self, summary: dict) -> None:
        """Print the metrics and write ``metrics.json`` to the log directory."""
        lines = [f"{k}: {v}" for k, v in summary.items()]
        self.out("\n".join(lines))
        if self.log_dir is not None:
            meta = {
                "goal": self.goal_mode,
                "env": self.env,
                "algorithm": self.policy.meta.get("algorithm"),
                "seed": self.policy.meta.get("seed"),
            }
            path = self.log_dir / "metrics.json"
            try:
                self.log_dir.mkdir(parents=True, exist_ok=True)
                path.write_text(json.dumps({**meta, **summary}, indent=2))
            except OSError as exc:
                raise RunFailed(
                    f"the metrics are printed above but {path} could not be written "
                    f"({exc.strerror or exc}), {self.torque.describe()}",
                    self.torque,
                ) from exc


def _named(prefix: str, values) -> dict:
    return {f"{prefix}_{d}": float(v) for d, v in zip(widowx.ACTUATED, values, strict=True)}


def _sleep_until(clock, deadline: float) -> None:
    """Sleep until ``clock() >= deadline``; the last millisecond is spun for accuracy.

    Sleeps are at most 10 ms and the clock is read again after each, so a clock that does
    not run at real time (tests run the loop on a faster one) is not overslept.
    """
    while True:
        left = deadline - clock()
        if left <= 0:
            return
        time.sleep(min(left - 0.001, 0.01) if left > 0.002 else 0)
