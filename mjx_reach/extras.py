"""Optional parts of the install: the core (JAX env, JAX trainers, evaluation on MJX and
MuJoCo, export, rendering, tuning) needs none of them; each feature that does names its extra
when it is missing, instead of failing on an import deep inside."""

from __future__ import annotations

import importlib.util

from mjx_reach.errors import ConfigError

EXTRAS = {
    "sb3": ("stable_baselines3", "sb3_contrib", "torch"),
    "pybullet": ("pybullet",),
    "brax": ("brax",),
}
"""Each extra of pyproject.toml and the modules it brings."""


def missing(extra: str) -> list[str]:
    """The modules of ``extra`` this environment cannot import."""
    return [m for m in EXTRAS[extra] if importlib.util.find_spec(m) is None]


def require(extra: str, feature: str) -> None:
    """Raise ``ConfigError`` naming the extra to install when ``feature`` cannot run here."""
    absent = missing(extra)
    if absent:
        raise ConfigError(
            f"{feature} needs the [{extra}] extra ({', '.join(absent)} not installed): "
            f"pip install -e '.[{extra}]' from the project root (make setup installs every extra)"
        )
