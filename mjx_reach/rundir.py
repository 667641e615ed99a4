"""Run directories that stay inside their root, say they are runs, and have one writer.

A run name is one path component: ASCII letters, digits, ``.``, ``_`` and ``-``, not starting
with ``.``, at most ``MAX_NAME`` characters; it is checked before anything is created, and the
run directory must be a real directory (not a symbolic link) directly under the runs root
(``--runs-dir``). Every run directory carries ``MARKER``; ``--overwrite`` clears only a directory
that does, and says what it deletes. A writer (train, resume, an evaluation that writes into the
run) holds an exclusive ``fcntl.flock`` on ``LOCK`` for as long as it writes: the OS releases it
when the process ends, however it ends, so a killed run never blocks its resume, and a second
writer is refused with the holder's pid and command.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import shutil
import socket
import sys
import time
from pathlib import Path

from mjx_reach.errors import ConfigError, shorten
from mjx_reach.invocation import LATEST

MAX_NAME = 100
NAME = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]*")
MARKER = ".mjx-reach-run"
LOCK = ".mjx-reach-lock"
RULE = (
    "one path component of ASCII letters, digits, '.', '_' and '-', not starting with '.', "
    f"at most {MAX_NAME} characters"
)


class RunBusyError(ConfigError):
    """Another process writes the run; the message names its pid and command."""


def check_name(name: str, flag: str = "--run") -> str:
    """``name`` if it is a run (or study) name, else a ``ConfigError`` quoting a short prefix."""
    if not isinstance(name, str) or len(name) > MAX_NAME or not NAME.fullmatch(name):
        raise ConfigError(
            f"{flag} {shorten(name, 40)} is not a name: use {RULE} "
            f"(--runs-dir chooses where runs go)",
            key=flag.lstrip("-").replace("-", "_"),
        )
    return name


def run_path(runs_dir, name: str, flag: str = "--run") -> Path:
    """``runs_dir/name`` once ``name`` is a name and that path is no link out of ``runs_dir``;
    ``latest`` (the link to the run trained last) gives the run it points to."""
    path = Path(runs_dir) / check_name(name, flag)
    if name == LATEST and path.is_symlink():
        path = Path(runs_dir) / check_name(os.readlink(path), f"{flag} {LATEST} ->")
    if path.is_symlink() or (path.exists() and path.resolve().parent != Path(runs_dir).resolve()):
        raise ConfigError(
            f"{path} is a symbolic link (to {path.resolve()}): a run directory must be a real "
            f"directory in {runs_dir}; pick another {flag} name or move the run there"
        )
    return path


def occupied(run_dir: Path) -> bool:
    """True if ``run_dir`` holds anything but its lock file."""
    return run_dir.is_dir() and any(p.name != LOCK for p in run_dir.iterdir())


def mark(run_dir: Path) -> None:
    """Label ``run_dir`` as a run of this project (what ``--overwrite`` requires)."""
    marker = run_dir / MARKER
    if not marker.exists():
        marker.write_text(json.dumps({"made_by": "mjx-reach", "created": time.time()}) + "\n")


def clear(run_dir: Path) -> None:
    """Delete the run in ``run_dir`` for ``--overwrite`` (all but its lock file, which the
    caller holds), saying what it deletes; refused for a directory without ``MARKER``."""
    if not (run_dir / MARKER).is_file():
        raise ConfigError(
            f"--overwrite refuses to delete {run_dir}: it has no {MARKER} file, so it is not a "
            "run made by mjx-reach train (or one made before runs were marked); delete it "
            "yourself if it is yours, or pick another --run name"
        )
    entries = [p for p in run_dir.iterdir() if p.name != LOCK]
    files = [p for e in entries for p in ([e] if not e.is_dir() else e.rglob("*")) if p.is_file()]
    size = sum(p.lstat().st_size for p in files)
    print(f"--overwrite: deleting the run in {run_dir} ({len(files)} files, {size / 1e6:.1f} MB)")
    for entry in entries:
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()


def _holder(path: Path) -> str:
    try:
        info = json.loads(path.read_text())
        return f"pid {info['pid']} on {info['host']} ({info['command']}, since {info['since']})"
    except (OSError, ValueError, KeyError, TypeError):
        return "another process (still starting)"


@contextlib.contextmanager
def writer(run_dir: Path):
    """Hold the run's lock while the body writes into ``run_dir`` (which must exist); a
    ``RunBusyError`` if another process holds it."""
    path = Path(run_dir) / LOCK
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise RunBusyError(
                f"{run_dir} is being written by {_holder(path)}: wait for it to end (or stop "
                "it), then run this again"
            ) from None
        info = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "command": " ".join(["mjx-reach", *sys.argv[1:]])[:200],
            "since": time.strftime("%Y-%m-%d %H:%M:%S"),
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(info).encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock (so does the end of the process)


@contextlib.contextmanager
def naming(path):
    """Yield ``Path(path)``; an ``OSError`` raised meanwhile that names no file gets this one,
    so its one-line message says where the write failed."""
    try:
        yield Path(path)
    except OSError as exc:
        if exc.filename:
            raise
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc


def write_text(path, text: str) -> None:
    """Write ``path`` whole or not at all (a temporary file renamed over it): a write that
    fails (disk full) leaves the previous version, and the error names ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with naming(path):
        try:
            tmp.write_text(text)
            os.replace(tmp, path)
        except OSError:
            tmp.unlink(missing_ok=True)
            raise


def ensure_free(run_dir: Path) -> None:
    """A ``RunBusyError`` now if another process writes ``run_dir`` (before it is read)."""
    with writer(run_dir):
        pass
