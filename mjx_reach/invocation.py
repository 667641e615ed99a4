"""The commands mjx-reach prints (resume a run, train a missing one, use tuned settings) name
the program the way this process was started, so each runs as printed from where it was run:
``mjx-reach`` when that is on ``PATH``, else the console script's path (``.venv/bin/mjx-reach``
after ``make setup``, which is how every ``make`` target calls it), else
``<python> -m train.cli``."""

from __future__ import annotations

import os
import shlex
import shutil
import sys
from pathlib import Path

NAME = "mjx-reach"
LATEST = "latest"
"""``<runs-dir>/latest``: a symlink to the newest run ``train`` started (``--run latest``)."""


def program() -> str:
    """This mjx-reach, as a shell word runnable from the current directory."""
    script = Path(sys.argv[0]) if sys.argv and sys.argv[0] else None
    if script is not None and script.name == NAME and script.is_file():
        on_path = shutil.which(NAME)
        if on_path and os.path.samefile(on_path, script):
            return NAME
        return shlex.quote(_shown(script))
    return f"{shlex.quote(_shown(Path(sys.executable)))} -m train.cli"


def command(*words) -> str:
    """``program()`` followed by ``words``, each quoted for a POSIX shell."""
    return " ".join([program(), *(shlex.quote(str(w)) for w in words)])


def _shown(path: Path) -> str:
    """``path`` relative to the current directory when inside it (``.venv/bin/x``), else
    absolute; a bare relative name gets ``./`` so the shell does not look it up on PATH."""
    absolute = Path(os.path.abspath(path))
    try:
        relative = absolute.relative_to(Path.cwd())
    except ValueError:
        return str(absolute)
    return str(relative) if len(relative.parts) > 1 else f"./{relative}"
