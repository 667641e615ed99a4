"""One registry of env names shared by every backend (JAX, MuJoCo C, PyBullet)."""

from __future__ import annotations

from dataclasses import replace

from mjx_reach.task import ReachConfig

ENVS: dict[str, ReachConfig] = {
    "WidowxReach-Fixed-v0": ReachConfig(goal="fixed"),
    "WidowxReach-Random-v0": ReachConfig(goal="random"),
}
"""Env1 (fixed goal) and Env2 (random goal) of the study; Env3/Env4 are the real arm."""


def env_config(name: str, **options) -> ReachConfig:
    """The named env's default config with ``options`` (ReachConfig fields) applied."""
    name = name.removeprefix("mjx_reach/")
    if name not in ENVS:
        raise ValueError(f"unknown env {name!r}; registered envs: {', '.join(ENVS)}")
    valid = ReachConfig.option_names()
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise ValueError(
            f"unknown option(s) {unknown} for {name}; valid options: {', '.join(valid)}"
        )
    return replace(ENVS[name], **options)


def make(name: str, **options):
    """The JAX env ``name`` (e.g. ``make("WidowxReach-Random-v0", obs="goal")``)."""
    from mjx_reach.reach import ReachEnv

    return ReachEnv(env_config(name, **options), name=name.removeprefix("mjx_reach/"))
