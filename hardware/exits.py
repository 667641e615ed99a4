"""Ways out of a robot run: the exit code of each cause and the signals that must stop the arm.

Every catchable signal that would end the process by default (HUP, INT, QUIT, TERM, USR1,
USR2, ALRM) is turned into ``Stopped`` inside ``SignalGuard``, so the run unwinds to its
torque-off path instead of dying with the servos powered. Only the first signal raises: a
second one (a double Ctrl-C, a terminal closing while the user presses Ctrl-C) arrives while
torque goes off and is recorded, not raised, so it cannot cut the shutdown short.

SIGPIPE is not a user's signal: the kernel sends it when a write hits a closed socket or pipe
(a serial-over-TCP link that dropped). Inside the guard it is ignored, as Python does by
default, so the write fails with EPIPE and the driver treats it as the comm fault it is.

Every way out of a run ends with torque off *read back* from the servos; where that read-back
fails the exit status is ``TORQUE_UNKNOWN``, whatever stopped the run.
"""

from __future__ import annotations

import signal
import threading

OK = 0
FAULT = 1  # a comm error after retries, a servo alarm or over-temperature
REFUSED = 2  # bad arguments, config or policy file: nothing was sent to the bus
SAFETY_STOP = 3  # plausibility, tracking or a non-finite action stopped the run
INTERNAL = 4  # an unexpected error inside the runner (a bug): torque went off all the same
TORQUE_UNKNOWN = 5  # torque off could not be read back from every servo: it may still be on
SIGNAL_BASE = 128  # a signal N ends the run with 128 + N, as a shell reports it

SIGNALS = (
    signal.SIGHUP,
    signal.SIGINT,
    signal.SIGQUIT,
    signal.SIGTERM,
    signal.SIGUSR1,
    signal.SIGUSR2,
    signal.SIGALRM,
)
"""The catchable signals whose default action ends the process (SIGPIPE aside: see above)."""

OFF = "torque is off (read back from every servo)"
MAY_BE_ON = (
    "TORQUE MAY BE ON: torque off could not be read back from every servo; switch off the "
    "12 V supply or run `mjx-reach-robot stop`"
)

CODES = {
    OK: f"done: every episode ran, {OFF}",
    FAULT: f"stopped on a fault (comm error, servo alarm, over-temperature, watchdog), {OFF}",
    REFUSED: "refused (arguments, robot config, policy file, log directory, port in use by "
    "another run): nothing was sent to the arm",
    SAFETY_STOP: "safety stop (implausible positions, tracking lost, non-finite action, "
    f"control rate off), {OFF}",
    INTERNAL: f"internal error, {OFF}: please report it with the message",
    TORQUE_UNKNOWN: MAY_BE_ON,
    **{SIGNAL_BASE + s: f"stopped by {s.name}, {OFF}" for s in SIGNALS},
}
"""Exit status of ``mjx-reach-robot run`` -> what it means (``--help`` prints this table)."""


class Stopped(BaseException):  # noqa: N818 - reads as "the run was stopped"
    """A signal asked the run to end. A BaseException, like KeyboardInterrupt, so that no
    ``except Exception`` on the way (a retry loop, the SDK) can swallow it."""

    def __init__(self, signum: int):
        self.signum = int(signum)
        super().__init__(f"stopped by {signal.Signals(signum).name}")

    @property
    def exit_code(self) -> int:
        return SIGNAL_BASE + self.signum


class SignalGuard:
    """Context manager: the first of ``SIGNALS`` raises ``Stopped`` in the main thread.

    ``defer()`` (called by the shutdown path) makes signals only recorded from then on; on
    leaving, a signal recorded but not raised is raised then, unless another exception is
    already on its way out. Outside the main thread it does nothing (Python only delivers
    signals there).

    ``final=True`` is for a process whose last act is this run (``mjx-reach-robot run``): on
    leaving, the signals are ignored instead of getting their old handlers back, so a late
    one (the second Ctrl-C of a double Ctrl-C) cannot turn the run's exit status into death
    by signal. The switch is one ``signal.signal`` call per signal: no window without one.
    """

    def __init__(self, final: bool = False):
        self.final = final
        self.signum: int | None = None
        self.raised = False
        self.deferred = False
        self._previous: dict[int, object] = {}

    def __enter__(self) -> SignalGuard:
        if threading.current_thread() is threading.main_thread():
            for s in SIGNALS:
                self._previous[s] = signal.signal(s, self._handle)
            self._previous[signal.SIGPIPE] = signal.signal(signal.SIGPIPE, signal.SIG_IGN)
        return self

    def _handle(self, signum, frame) -> None:
        if self.signum is not None:
            return  # a second signal while the first one's shutdown runs
        self.signum = signum
        if not self.deferred:
            self.raised = True
            raise Stopped(signum)

    def defer(self) -> None:
        self.deferred = True

    def __exit__(self, kind, exc, tb) -> None:
        for s, handler in self._previous.items():
            ignore = self.final and s != signal.SIGPIPE
            signal.signal(s, signal.SIG_IGN if ignore else handler)
        self._previous.clear()
        if self.signum is not None and not self.raised and kind is None:
            raise Stopped(self.signum)


def describe() -> str:
    """The exit-code table as text, for ``--help`` and the README."""
    return "\n".join(f"  {code:>3}  {text}" for code, text in sorted(CODES.items()))
