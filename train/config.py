"""Typed run configuration, resolved from defaults, RL-Zoo-style YAML files and the CLI.

Precedence (later wins): dataclass defaults < ``train/hparams/<algo>.yaml`` (``default``, then
``<env>``, then ``<env>/<obs>`` sections) < a user ``--hparams`` file (same layout, or flat) <
CLI flags and ``--set key=value``.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from mjx_reach.errors import ConfigError
from mjx_reach.registry import ENVS, env_config
from mjx_reach.task import ReachConfig

HPARAMS_DIR = Path(__file__).resolve().parent / "hparams"
ENV_OPTION_KEYS = tuple(k for k in ReachConfig.option_names() if k != "obs")


@dataclass
class RunConfig:
    """What to train, for how long, and where the results go."""

    algo: str = "ppo"
    env: str = "WidowxReach-Fixed-v0"
    obs: str = "paper"
    env_options: dict = field(default_factory=dict)  # other ReachConfig fields (reward, ...)
    seeds: int = 1
    seed: int = 0  # the first seed; seeds are seed, seed+1, ...
    total_steps: int = 2_000_000  # env steps per seed
    run: str = ""
    runs_dir: str = "runs"
    eval_episodes: int = 100
    checkpoint_every: int = 1  # chunks between checkpoints

    def env_kwargs(self) -> dict:
        return {"obs": self.obs, **self.env_options}

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _coerce(name: str, value, annotation):
    """Convert a YAML/CLI value to a dataclass field's type, or fail naming the field."""
    origin = typing.get_origin(annotation)
    try:
        if annotation in (int, "int"):
            if isinstance(value, float) and not value.is_integer():
                raise ValueError
            return int(float(value)) if isinstance(value, str) else int(value)
        if annotation in (float, "float"):
            return float(value)
        if annotation in (bool, "bool"):
            if isinstance(value, str):
                if value.lower() not in ("true", "false", "1", "0", "yes", "no"):
                    raise ValueError
                return value.lower() in ("true", "1", "yes")
            return bool(value)
        if annotation in (str, "str"):
            return str(value)
        if origin is tuple or str(annotation).startswith("tuple"):
            if isinstance(value, str):
                value = [int(v) for v in value.strip("()[] ").split(",") if v.strip()]
            return tuple(int(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}={value!r} is not a valid {annotation}") from None
    return value


def apply(obj, values: dict, where: str):
    """A copy of dataclass ``obj`` with ``values`` set; unknown keys fail listing valid ones."""
    hints = typing.get_type_hints(type(obj))
    names = {f.name for f in dataclasses.fields(obj)}
    unknown = sorted(set(values) - names)
    if unknown:
        raise ConfigError(
            f"unknown key(s) {unknown} in {where}; valid keys: {', '.join(sorted(names))}"
        )
    return dataclasses.replace(obj, **{k: _coerce(k, v, hints[k]) for k, v in values.items()})


def load_yaml(path: Path) -> dict:
    try:
        data = yaml.safe_load(Path(path).read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path} is not valid YAML: {exc}") from exc
    except FileNotFoundError:
        raise ConfigError(f"no hyperparameter file at {path}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path} must hold a mapping of keys to values")
    return data


def sections(data: dict, env: str, obs: str) -> dict:
    """Merge the ``default``, ``<env>`` and ``<env>/<obs>`` sections of an RL-Zoo-style file.

    A file with none of these sections is taken as one flat section.
    """
    keyed = {"default", env, f"{env}/{obs}"} | set(ENVS) | {k for k in data if "/" in str(k)}
    if not any(k in keyed for k in data):
        return dict(data)
    merged: dict = {}
    for key in ("default", env, f"{env}/{obs}"):
        section = data.get(key) or {}
        if not isinstance(section, dict):
            raise ConfigError(f"section {key!r} must be a mapping")
        merged.update(section)
    return merged


def split(values: dict, algo_config) -> tuple[dict, dict, dict]:
    """Split flat keys into run-config, env-option and algorithm-config values."""
    run_keys = {f.name for f in dataclasses.fields(RunConfig)}
    algo_keys = {f.name for f in dataclasses.fields(algo_config)}
    run, env, algo = {}, {}, {}
    for key, value in values.items():
        if key in run_keys:
            run[key] = value
        elif key in ENV_OPTION_KEYS:
            env[key] = value
        elif key in algo_keys:
            algo[key] = value
        else:
            valid = sorted(run_keys | set(ENV_OPTION_KEYS) | algo_keys)
            raise ConfigError(f"unknown key {key!r}; valid keys: {', '.join(valid)}")
    return run, env, algo


def resolve(algo_config_cls, run: RunConfig, overrides: list[dict], env_name: str, obs: str):
    """Resolve the run and algorithm configs from the bundled YAML and ``overrides``."""
    algo_cfg = algo_config_cls()
    bundled = HPARAMS_DIR / f"{run.algo}.yaml"
    layers = [sections(load_yaml(bundled), env_name, obs)] if bundled.exists() else []
    for values in layers + overrides:
        run_vals, env_vals, algo_vals = split(values, algo_cfg)
        run = apply(run, run_vals, "the run config")
        if env_vals:
            run = dataclasses.replace(run, env_options={**run.env_options, **env_vals})
        algo_cfg = apply(algo_cfg, algo_vals, f"the {run.algo} config")
    env_config(run.env, **run.env_kwargs())  # fail early on a bad env name or option
    return run, algo_cfg


def parse_set(items: list[str]) -> dict:
    """``["lr=0.001", "hidden=64,64"]`` -> dict; values parsed as YAML scalars."""
    out = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set expects key=value, got {item!r}")
        key, value = item.split("=", 1)
        out[key.strip()] = yaml.safe_load(value)
    return out
