"""One way to declare and check what a config accepts, shared by every config of the project.

A field declares its rule beside it, ``num_envs: int = option(128, at_least(1))``; a rule
between fields is declared once on its class, ``TOGETHER = (Together(keys, problem), ...)``.
``validate`` checks a dataclass against both: each value's type (from the annotation), its
finiteness and its rule, then the class's ``TOGETHER`` rules. A bad value raises the one
:class:`ConfigError`, whose message names the key, the value, what is allowed and where the
value came from. Standard library only: the robot PC imports it (``hardware.config``) as do
the env options (``mjx_reach.task``) and the training configs (``train.config``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import typing
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from numbers import Integral, Real

RULE = "rule"
"""The key of a field's rule in its ``dataclasses.field`` metadata."""
FILLED = "filled"
"""Metadata key of a field the program fills (not a user option); its value says from what."""


class ConfigError(ValueError):
    """A bad option value or key; the message is one line that names the key and the fix.

    ``key`` is the option at fault (when there is one), so a caller can add where it was read.
    """

    def __init__(self, message: str, key: str | None = None):
        super().__init__(message)
        self.key = key


def shorten(value, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters: messages quote a prefix of long input."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit]}… ({len(text):,} characters)"


def did_you_mean(word, choices: Iterable) -> str:
    """``" (did you mean 'gamma'?)"`` for the closest of ``choices``, or ``""`` if none is close."""
    if len(str(word)) > 100:
        return ""
    close = difflib.get_close_matches(str(word), [str(c) for c in choices], n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


@dataclass(frozen=True)
class Rule:
    """What one option accepts: a range (each end open or closed) or a set of choices.

    For a tuple field the range applies to each entry; ``size`` fixes the number of entries,
    ``nonempty`` forbids none (an empty string too). ``optional`` lets ``None`` through
    (SB3's ``target_kl``).
    """

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple = ()
    nonempty: bool = False
    optional: bool = False
    size: int | None = None

    def allowed(self) -> str:
        """The rule in words: ``"> 0 and <= 1"``, ``"one of a, b"``, ``""`` for any value."""
        if self.choices:
            return "one of " + ", ".join(map(str, self.choices))
        parts = []
        if self.low is not None:
            parts.append(f"{'>' if self.low_open else '>='} {self.low:g}")
        if self.high is not None:
            parts.append(f"{'<' if self.high_open else '<='} {self.high:g}")
        return " and ".join(parts)

    def admits(self, value) -> bool:
        """Whether one (scalar) value satisfies the range or choices."""
        if self.choices:
            return value in self.choices
        if isinstance(value, str | bool) or not isinstance(value, Real):
            return True  # types are checked by ``validate``
        if not math.isfinite(value):
            return False
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        return self.high is None or (value < self.high if self.high_open else value <= self.high)


ANY = Rule()
"""The explicit marker of a field that takes any value of its type (numbers: any finite one)."""


def at_least(low: float) -> Rule:
    return Rule(low=low)


def positive() -> Rule:
    return Rule(low=0, low_open=True)


def between(low: float, high: float, low_open: bool = False, high_open: bool = False) -> Rule:
    return Rule(low=low, high=high, low_open=low_open, high_open=high_open)


def fraction(low_open: bool = False, high_open: bool = False) -> Rule:
    """A value in [0, 1], with either end optionally excluded."""
    return between(0, 1, low_open, high_open)


def one_of(*choices) -> Rule:
    return Rule(choices=choices)


def option(default=dataclasses.MISSING, rule: Rule = ANY, *, factory=None, filled: str = ""):
    """A dataclass field with its rule; ``filled`` names what the program fills it from, when
    it is not a user option (``total_updates``: from ``total_steps``)."""
    metadata = {RULE: rule, **({FILLED: filled} if filled else {})}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def _metadata(cls, name: str, key: str):
    """``key`` of the metadata of field ``name``, from the nearest class of ``cls``'s MRO that
    declares it: a subclass that only gives a field a new default keeps its parent's rule."""
    for klass in cls.__mro__:
        f = vars(klass).get("__dataclass_fields__", {}).get(name)
        if f is not None and key in f.metadata:
            return f.metadata[key]
    return None


def rule_for(cls, name: str) -> Rule | None:
    """The rule field ``name`` of dataclass ``cls`` declares (``ANY`` included), else None."""
    return _metadata(cls, name, RULE)


def filled_fields(cls) -> dict[str, str]:
    """The fields of ``cls`` the program fills, each with what it is filled from."""
    names = (f.name for f in dataclasses.fields(cls))
    return {n: src for n in names if (src := _metadata(cls, n, FILLED))}


def undeclared(cls) -> list[str]:
    """The fields of dataclass ``cls`` without a declared rule (not even ``ANY``)."""
    return [f.name for f in dataclasses.fields(cls) if rule_for(cls, f.name) is None]


@dataclass(frozen=True)
class Together:
    """A rule between fields, declared once on its class in ``TOGETHER``: ``problem(config)``
    is None when it holds, else the message (or ``(message, key)``); ``keys`` are the fields
    involved (the first is the error's key unless the problem names another)."""

    keys: tuple[str, ...]
    problem: Callable[[typing.Any], str | tuple[str, str] | None]


def divides(part: str, whole: str, *, keys=(), label: str = "", why=None) -> Together:
    """The rule "``part`` divides ``whole``" (fields or properties of the config): the message
    names both values, ``label`` how ``whole`` is made, ``why(config)`` (or a string) the reason;
    ``keys`` are the fields involved beside ``part`` (default ``whole``)."""

    def problem(c):
        p, w = getattr(c, part), getattr(c, whole)
        if w % p == 0:
            return None
        reason = why(c) if callable(why) else why
        return f"{part}={p} must divide {label or whole}={w}" + (f" {reason}" if reason else "")

    return Together((part, *(keys or (whole,))), problem)


_KIND_WORDS = {int: "a whole number", float: "a number", bool: "True or False", str: "a string"}


def _kind(hint) -> tuple[type | None, type | None]:
    """(kind, entry kind) of an annotation: ``(tuple, int)`` for ``tuple[int, ...]``."""
    origin = typing.get_origin(hint)
    if hint is tuple or origin is tuple:
        args = [a for a in typing.get_args(hint) if a is not Ellipsis]
        return tuple, (args[0] if args and args[0] in _KIND_WORDS else None)
    if origin is not None or hint in (dict, list):
        return (dict if dict in (hint, origin) else None), None
    return (hint if hint in _KIND_WORDS else None), None


def _is(value, kind) -> bool:
    if kind is bool:
        return isinstance(value, bool) or type(value).__name__ == "bool_"
    if kind is int:
        return isinstance(value, Integral) and not isinstance(value, bool)
    if kind is float:
        return isinstance(value, Real) and not isinstance(value, bool)
    return isinstance(value, kind)


def _requirement(rule: Rule, kind, entry) -> str:
    """What a field must be, in words: its type and rule (``"a whole number >= 1"``)."""
    text = rule.allowed()
    if kind is tuple:
        nouns = {int: "whole numbers", float: "finite numbers"}.get(entry, "values")
        count = f"{rule.size} " if rule.size else ""
        empty = "non-empty " if rule.nonempty else ""
        return f"a {empty}list of {count}{nouns}" + (f" {text}" if text else "")
    if rule.choices:
        return text
    if kind in (int, float):
        noun = "a whole number" if kind is int else "a finite number"
        return f"{noun} {text}" if text else noun
    if kind is str and rule.nonempty:
        return "a non-empty string"
    return _KIND_WORDS.get(kind, text or "any value")


def _fault(value, rule: Rule, kind, entry) -> str | None:
    """Why ``value`` breaks its field's type or rule (None when it does not)."""
    if value is None:
        return None if rule.optional else "missing"
    if kind is tuple:
        if not isinstance(value, tuple | list):
            return "not a list"
        if rule.size is not None and len(value) != rule.size:
            return f"{len(value)} entries"
        if rule.nonempty and not value:
            return "empty"
        for i, v in enumerate(value):
            if entry is not None and not _is(v, entry) or not rule.admits(v):
                return f"entry {i} is {shorten(v)}"
        return None
    if kind is not None and not _is(value, kind):
        return "wrong type"
    if rule.nonempty and not value:
        return "empty"
    return None if rule.admits(value) else "out of range"


def check_field(obj, name: str, hint, origin: dict, what: str, label: str = "") -> None:
    """Check field ``name`` of ``obj``: its type, finiteness and rule; a ConfigError naming it
    as ``label`` (default: its name)."""
    label = label or name
    value = getattr(obj, name)
    rule = rule_for(type(obj), name) or ANY
    kind, entry = _kind(hint)
    fault = _fault(value, rule, kind, entry)
    if fault is None:
        return
    shown = list(value) if isinstance(value, tuple) else value
    hint_text = did_you_mean(value, rule.choices) if rule.choices else ""
    detail = f" ({fault})" if "entr" in fault else ""  # which entry, or how many there are
    context = f" in the {what}" if what else ""
    where = f" (from {origin[name]})" if name in origin else ""
    raise ConfigError(
        f"{label}={shorten(shown)}{context} is not allowed: {label} must be "
        f"{_requirement(rule, kind, entry)}{hint_text}{detail}{where}",
        key=name,
    )


def validate(obj, origin: dict | None = None, what: str = "", names: dict | None = None):
    """Check every field of dataclass ``obj`` against its type and rule, then the class's
    ``TOGETHER`` rules; returns ``obj``.

    ``origin`` maps a key to where its value came from (a file, ``--set``), named in the error;
    ``what`` names the config (``"ppo config"``); ``names`` maps a field to the name a user
    writes (``"control.rate_hz"``).
    """
    origin, names = origin or {}, names or {}
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        check_field(obj, f.name, hints.get(f.name), origin, what, names.get(f.name, f.name))
    for together in getattr(type(obj), "TOGETHER", ()):
        problem = together.problem(obj)
        if problem:
            message, key = problem if isinstance(problem, tuple) else (problem, together.keys[0])
            sources = sorted({origin[k] for k in together.keys if k in origin})
            src = f" (from {', '.join(sources)})" if sources else ""
            context = f" in the {what}" if what else ""
            raise ConfigError(f"{message}{context}{src}", key=key)
    return obj
