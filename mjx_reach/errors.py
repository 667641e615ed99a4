"""The one exception for bad user input, and helpers that make its message useful.

Every option a user can type (CLI flags, ``--set``, hyperparameter YAML, ``mjx_reach.make`` and
``gymnasium.make`` keywords) is checked when it is read; a bad one raises :class:`ConfigError`
whose message is one line naming the key, the value, what is allowed and where it came from.
CLIs print ``error: <message>`` and exit 2 for it instead of a traceback.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class ConfigError(ValueError):
    """A bad option value or key; the message is one line that names the key and the fix.

    ``key`` is the option at fault (when there is one), so a caller can add where it was read.
    """

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """``" (did you mean 'gamma'?)"`` for the closest of ``choices``, or ``""`` if none is close."""
    close = difflib.get_close_matches(str(word), [str(c) for c in choices], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def unknown_key(key: str, choices: Iterable[str], where: str, what: str = "key") -> ConfigError:
    """A ConfigError for an unknown ``key`` read from ``where``, with the likely intended one."""
    choices = sorted(str(c) for c in choices)
    hint = did_you_mean(key, choices)
    return ConfigError(
        f"unknown {what} {key!r} in {where}{hint}; valid {what}s: {', '.join(choices)}",
        key=str(key),
    )
