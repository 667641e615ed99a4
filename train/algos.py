"""The one registry of training algorithms, JAX and Stable-Baselines3 alike.

An entry names the algorithm's family and the class behind it (imported on demand, so listing
the algorithms imports neither torch nor a trainer). Everything else follows from the entry:
the config class (``train.runner.config_class``), the bundled hyperparameters
(``train.config.bundled_hparams``) and the Optuna search space. Adding an algorithm is one
``Algo(...)`` line in ``ALGOS``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path

from mjx_reach.errors import ConfigError, did_you_mean

JAX_ONPOLICY = "jax_onpolicy"
JAX_OFFPOLICY = "jax_offpolicy"
SB3 = "sb3"
FAMILIES = (JAX_ONPOLICY, JAX_OFFPOLICY, SB3)
SEARCH_DIR = Path(__file__).resolve().parent / "search"


@dataclass(frozen=True)
class Algo:
    """One algorithm: ``target`` is ``module:attr`` of its JAX trainer or its SB3 class."""

    name: str
    family: str
    target: str

    @property
    def is_jax(self) -> bool:
        return self.family != SB3

    @property
    def search_space(self) -> Path:
        """The bundled Optuna search space of ``mjx-reach tune``."""
        return SEARCH_DIR / f"{self.name}.yaml"

    def load(self):
        """The class ``target`` names: a JAX trainer class or an SB3 algorithm class."""
        module, attr = self.target.split(":")
        return getattr(importlib.import_module(module), attr)


ALGOS: dict[str, Algo] = {
    a.name: a
    for a in (
        Algo("ppo", JAX_ONPOLICY, "train.ppo:PPO"),
        Algo("a2c", JAX_ONPOLICY, "train.a2c:A2C"),
        Algo("trpo", JAX_ONPOLICY, "train.trpo:TRPO"),
        Algo("acktr", JAX_ONPOLICY, "train.acktr:ACKTR"),
        Algo("sac", JAX_OFFPOLICY, "train.offpolicy:SAC"),
        Algo("td3", JAX_OFFPOLICY, "train.offpolicy:TD3"),
        Algo("ddpg", JAX_OFFPOLICY, "train.offpolicy:DDPG"),
        Algo("sac_her", JAX_OFFPOLICY, "train.offpolicy:SACHER"),
        Algo("td3_her", JAX_OFFPOLICY, "train.offpolicy:TD3HER"),
        Algo("sb3_a2c", SB3, "stable_baselines3:A2C"),
        Algo("sb3_ppo", SB3, "stable_baselines3:PPO"),
        Algo("sb3_trpo", SB3, "sb3_contrib:TRPO"),
        Algo("sb3_ddpg", SB3, "stable_baselines3:DDPG"),
        Algo("sb3_sac", SB3, "stable_baselines3:SAC"),
        Algo("sb3_td3", SB3, "stable_baselines3:TD3"),
        Algo("sb3_sac_her", SB3, "stable_baselines3:SAC"),
        Algo("sb3_td3_her", SB3, "stable_baselines3:TD3"),
    )
}
"""Every algorithm ``mjx-reach train`` and ``tune`` know. SB3 ``*_her`` entries add SB3's
``HerReplayBuffer`` on the dict observations."""


def get(name: str) -> Algo:
    """The registry entry of ``name``, or a ConfigError listing every name (and the close one)."""
    if name not in ALGOS:
        raise ConfigError(
            f"unknown algorithm {name!r}{did_you_mean(name, ALGOS)}; "
            f"choose one of: {', '.join(sorted(ALGOS))}"
        )
    return ALGOS[name]


def jax_names() -> list[str]:
    """The JAX algorithms (both families), in registry order."""
    return [a.name for a in ALGOS.values() if a.is_jax]


def trainer_class(name: str):
    """The JAX trainer class of ``name`` (a ConfigError for unknown or SB3 names)."""
    algo = get(name)
    if not algo.is_jax:
        raise ConfigError(f"{name!r} is an SB3 baseline, not a JAX trainer")
    return algo.load()
