"""Policy files for the tests, written by the product's own exporter (``train.export``), so
their meta is the one a trained agent ships with and cannot drift from it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hardware.observation import SIZES
from hardware.policy import load_policy, save_policy
from train.common import PolicyExport
from train.export import export_policy

ENV_NAMES = {"fixed": "WidowxReach-Fixed-v0", "random": "WidowxReach-Random-v0"}


def random_layers(rng, obs: str, hidden=(16,), weight=0.3, bias=0.0, actions: int = 6) -> list:
    """(kernel, bias) pairs from ``obs``'s input size through ``hidden`` to ``actions``;
    ``weight`` is the kernels' std, or ``"fan_in"`` for 1/sqrt(inputs)."""
    sizes = [SIZES[obs], *hidden, actions]
    layers = []
    for a, b in zip(sizes[:-1], sizes[1:], strict=True):
        std = 1 / np.sqrt(a) if weight == "fan_in" else weight
        layers.append((rng.normal(0, std, (a, b)), rng.normal(0, bias, b) if bias else np.zeros(b)))
    return layers


def write_policy(
    path,
    layers,
    *,
    goal: str = "fixed",
    obs: str = "goal",
    activation: str = "tanh",
    squash: str = "tanh",
    normalize: bool = False,
    obs_mean=None,
    obs_var=None,
    algorithm: str = "ppo",
    seed: int = 0,
    env_meta: dict | None = None,
    **env_options,
) -> Path:
    """Export ``layers`` as the policy of the ``goal`` env (``ENV_NAMES``) with observation
    layout ``obs`` and the env options given (ReachConfig fields). ``env_meta`` replaces
    entries of the exported env settings that are no env option (the arm's bounds, say), to
    make a file for another arm."""
    size = SIZES[obs]
    exported = PolicyExport(
        layers=[(np.asarray(k), np.asarray(b)) for k, b in layers],
        obs_mean=np.zeros(size) if obs_mean is None else np.asarray(obs_mean),
        obs_var=np.ones(size) if obs_var is None else np.asarray(obs_var),
        normalize=normalize,
        activation=activation,
        squash=squash,
    )
    env_name = ENV_NAMES[goal]
    path = export_policy(
        Path(path),
        exported,
        algorithm=algorithm,
        seed=seed,
        env_name=env_name,
        env_kwargs={"obs": obs, **env_options},
    )
    if env_meta:
        policy = load_policy(path)
        meta = {k: v for k, v in policy.meta.items() if k not in ("format", "format_version")}
        meta["env"] = {**meta["env"], **env_meta}
        save_policy(path, policy.layers, policy.obs_mean, policy.obs_var, meta)
    return path
