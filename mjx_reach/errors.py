"""Bad user input: the one exception (``hardware.validation.ConfigError``) and helpers that
make its message useful.

Every option a user can type (CLI flags, ``--set``, hyperparameter YAML, ``mjx_reach.make`` and
``gymnasium.make`` keywords) is checked when it is read; a bad one raises :class:`ConfigError`
whose message is one line naming the key, the value, what is allowed and where it came from.
CLIs print ``error: <message>`` and exit 2 for it (``train.cli`` also for the few other input
errors of its ``BAD_INPUT_TYPES``) instead of a traceback; ``io_error_line`` is the one line for
a failed write (disk full, I/O error), naming the path and the free space left there.
"""

from __future__ import annotations

import errno
import shutil
from collections.abc import Iterable
from pathlib import Path

from hardware.validation import ConfigError, did_you_mean, shorten

__all__ = ["ConfigError", "did_you_mean", "shorten"]


def unknown_key(key: str, choices: Iterable[str], where: str, what: str = "key") -> ConfigError:
    """A ConfigError for an unknown ``key`` read from ``where``, with the likely intended one."""
    choices = sorted(str(c) for c in choices)
    hint = did_you_mean(key, choices)
    return ConfigError(
        f"unknown {what} {shorten(key)} in {where}{hint}; valid {what}s: {', '.join(choices)}",
        key=str(key),
    )


def free_space(path) -> str:
    """Free space on the filesystem of ``path`` (its nearest existing parent), e.g. ``"12 MiB"``."""
    folder = Path(path).absolute()
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    try:
        free = shutil.disk_usage(folder).free
    except OSError:
        return "unknown"
    for unit, scale in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if free >= scale:
            return f"{free / scale:.1f} {unit}"
    return f"{free} bytes"


def io_error_line(exc: OSError) -> str:
    """One line for a failed read or write: the path, the reason and the free space there."""
    path = exc.filename or "(unknown path)"
    reason = exc.strerror or str(exc) or type(exc).__name__
    name = errno.errorcode.get(exc.errno or 0)
    code = f" [{name}]" if name else ""
    return f"{path}: {reason}{code}; {free_space(path)} free on its filesystem"
