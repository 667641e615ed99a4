"""One registry of env names shared by every backend (JAX, MuJoCo C, PyBullet)."""

from __future__ import annotations

from dataclasses import replace

from mjx_reach.errors import ConfigError, did_you_mean, unknown_key
from mjx_reach.task import ReachConfig

ENVS: dict[str, ReachConfig] = {
    "WidowxReach-Fixed-v0": ReachConfig(goal="fixed"),
    "WidowxReach-Random-v0": ReachConfig(goal="random"),
}
"""Env1 (fixed goal) and Env2 (random goal) of the study; Env3/Env4 are the real arm."""


def env_config(name: str, **options) -> ReachConfig:
    """The named env's default config with ``options`` (ReachConfig fields) applied.

    A bad name, an unknown option or a bad value raises ``ConfigError`` naming it.
    """
    if not isinstance(name, str):
        raise ConfigError(f"env name must be a string such as {next(iter(ENVS))!r}, not {name!r}")
    name = name.removeprefix("mjx_reach/")
    if name not in ENVS:
        hint = did_you_mean(name, ENVS)
        raise ConfigError(f"unknown env {name!r}{hint}; registered envs: {', '.join(ENVS)}")
    valid = ReachConfig.option_names()
    for option in options:
        if option not in valid:
            raise unknown_key(option, valid, f"the options of {name}", what="env option")
    return replace(ENVS[name], **options)


def make(name: str, **options):
    """The JAX env ``name`` (e.g. ``make("WidowxReach-Random-v0", obs="goal")``)."""
    from mjx_reach.reach import ReachEnv

    return ReachEnv(env_config(name, **options), name=name.removeprefix("mjx_reach/"))
