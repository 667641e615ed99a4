"""Typed run configuration, resolved from defaults, RL-Zoo-style YAML files and the CLI.

Precedence (later wins): dataclass defaults < ``train/hparams/<algo>.yaml`` (``default``, then
``<env>``, then ``<env>/<obs>`` sections, then on a CPU its ``cpu`` section) < a user
``--hparams`` file (same layout, or flat) < CLI flags and ``--set key=value``. Every value is
checked when read against the rule its field declares (``hardware.validation``): a bad one raises
``ConfigError`` naming the key, the value, what is allowed and the layer it came from.
"""

from __future__ import annotations

import dataclasses
import os
import re
import typing
from dataclasses import dataclass
from pathlib import Path

import yaml

from hardware import validation
from hardware.validation import (
    ANY,
    ConfigError,
    Rule,
    Together,
    at_least,
    between,
    fraction,
    one_of,
    option,
    positive,
    rule_for,
)
from mjx_reach.errors import did_you_mean, shorten, unknown_key
from mjx_reach.registry import ENVS, env_config
from mjx_reach.task import OBS_LAYOUTS, ReachConfig
from train import platform

__all__ = [
    "ANY",
    "ConfigError",
    "Rule",
    "Together",
    "at_least",
    "between",
    "fraction",
    "one_of",
    "option",
    "positive",
]

HPARAMS_DIR = Path(__file__).resolve().parent / "hparams"
ENV_OPTION_KEYS = tuple(k for k in ReachConfig.option_names() if k != "obs")


@dataclass
class RunConfig:
    """What to train, for how long, and where the results go."""

    algo: str = option("ppo")  # a name of train.algos (checked there)
    env: str = option("WidowxReach-Fixed-v0")  # a name of mjx_reach.registry (checked there)
    obs: str = option("paper", rule_for(ReachConfig, "obs"))  # the env option's rule
    env_options: dict = option(rule=ANY, factory=dict)  # other ReachConfig fields (reward, ...)
    seeds: int = option(1, at_least(1))
    seed: int = option(0, at_least(0))  # the first seed; seeds are seed, seed+1, ...
    total_steps: int = option(2_000_000, at_least(1))  # env steps per seed
    run: str = option("")
    runs_dir: str = option("runs")
    eval_episodes: int = option(100, at_least(1))
    checkpoint_every: int = option(1, at_least(1))  # chunks between checkpoints
    # and at least this many seconds (0: every such chunk)
    checkpoint_interval_s: float = option(30.0, at_least(0))
    # "auto" | "cpu" | "gpu": which bundled scale (train.platform)
    platform: str = option("auto", one_of(*platform.PLATFORMS))

    def env_kwargs(self) -> dict:
        return {"obs": self.obs, **self.env_options}

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def plain(d: dict) -> dict:
    """``d`` with its tuples as lists (the form a config takes in YAML and JSON files)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def validate(obj, origin: dict | None = None, what: str = "config"):
    """Check every field of config ``obj`` against its declared rule, then its class's rules
    between fields (``hardware.validation.validate``); returns ``obj``."""
    return validation.validate(obj, origin, what)


def _what(obj) -> str:
    name = type(obj).__name__.removesuffix("Config")
    return "run config" if isinstance(obj, RunConfig) else f"{name} config"


def _coerce(name: str, value, annotation, where: str):
    """Convert a YAML/CLI value to a dataclass field's type, or fail naming the field."""
    origin = typing.get_origin(annotation)
    try:
        if value is None:
            return value
        if annotation in (int, "int"):
            if isinstance(value, bool):
                raise ValueError
            number = float(value) if isinstance(value, str) else value
            if isinstance(number, float) and not number.is_integer():
                raise ValueError
            return int(number)
        if annotation in (float, "float"):
            if isinstance(value, bool):
                raise ValueError
            return float(value)
        if annotation in (bool, "bool"):
            if isinstance(value, str):
                if value.lower() not in ("true", "false", "1", "0", "yes", "no"):
                    raise ValueError
                return value.lower() in ("true", "1", "yes")
            if value not in (0, 1):
                raise ValueError
            return bool(value)
        if annotation in (str, "str"):
            if not isinstance(value, str | int | float) or isinstance(value, bool):
                raise ValueError
            return str(value)
        if annotation is tuple or origin is tuple or str(annotation).startswith("tuple"):
            if isinstance(value, str):
                value = [v for v in value.strip("()[] ").split(",") if v.strip()]
            if isinstance(value, int | float):
                value = [value]
            return tuple(_coerce(name, v, int, where) for v in value)
        if annotation in (dict, "dict") and not isinstance(value, dict):
            raise ValueError
    except (TypeError, ValueError, OverflowError):
        kind = getattr(annotation, "__name__", str(annotation))
        kind = "list of whole numbers" if tuple in (origin, annotation) else kind
        kind = {"int": "whole number", "float": "number", "bool": "true/false"}.get(kind, kind)
        message = f"{name}={shorten(value)} is not a {kind} (from {where})"
        raise ConfigError(message, key=name) from None
    return value


def apply(obj, values: dict, where: str, origin: dict | None = None):
    """A copy of dataclass ``obj`` with ``values`` (read from ``where``) set and checked.

    Unknown keys fail with the likely intended key; ``origin`` records where each key came from.
    """
    hints = typing.get_type_hints(type(obj))
    names = {f.name for f in dataclasses.fields(obj)}
    filled = validation.filled_fields(type(obj))
    for key in values:
        if key not in names:
            raise unknown_key(key, names, where)
        if key in filled:
            raise ConfigError(
                f"{key} is not an option: the runner fills it from {filled[key]} "
                f"(remove it from {where}; set {filled[key]} instead)",
                key=key,
            )
    if origin is not None:
        origin.update(dict.fromkeys(values, where))
    coerced = {k: _coerce(k, v, hints[k], where) for k, v in values.items()}
    new = dataclasses.replace(obj, **coerced)
    for f in dataclasses.fields(new):
        if f.name in values:  # each value as it is read; ``validate`` checks the whole
            validation.check_field(new, f.name, hints[f.name], {f.name: where}, _what(new))
    return new


MAX_YAML_CHARS = 1 << 20
"""The most characters of YAML read from one file or ``--set`` value."""


class _NoAliasLoader(yaml.SafeLoader):
    """PyYAML's safe loader without aliases (``*name``, ``<<: *name``): what a document builds
    is then bounded by its length (an alias bomb of a few hundred characters is refused)."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise yaml.composer.ComposerError(
                None, None, f"YAML aliases (*{event.anchor}) are not accepted", event.start_mark
            )
        return super().compose_node(parent, index)


# YAML 1.1 reads a float without a dot (3e-4, 1e5) as a string; a configuration means the
# number, as YAML 1.2 does (hyperparameter files, --set, the study's ablations)
_NoAliasLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)[eE][-+]?[0-9]+$"),
    list("-+.0123456789"),
)


def parse_yaml(text: str, where: str):
    """``text`` (read from ``where``) parsed as YAML, bounded: at most ``MAX_YAML_CHARS``
    characters, no aliases, safe tags only; a ``ConfigError`` quoting a short part otherwise."""
    if len(text) > MAX_YAML_CHARS:
        raise ConfigError(f"{where} is longer than {MAX_YAML_CHARS:,} characters: not read")
    try:
        return yaml.load(text, Loader=_NoAliasLoader)
    except yaml.YAMLError as exc:
        reason = " ".join(str(exc).strip().splitlines()[:3])[:200]
        raise ConfigError(f"{where} is not valid YAML: {reason}") from None
    except RecursionError:
        raise ConfigError(f"{where} nests too deeply to be a configuration") from None


def read_text(path: Path, what: str = "file") -> str:
    """The text of ``path``, at most ``MAX_YAML_CHARS`` characters, or a ``ConfigError``."""
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read(MAX_YAML_CHARS + 1)
    except FileNotFoundError:
        raise ConfigError(f"no {what} at {path}") from None
    except (IsADirectoryError, UnicodeDecodeError, PermissionError) as exc:
        raise ConfigError(f"cannot read {what} {path}: {shorten(str(exc), 200)}") from None
    return text


def load_yaml(path: Path, what: str = "hyperparameter file") -> dict:
    """The mapping in the YAML file ``path`` (bounded: ``parse_yaml``)."""
    data = parse_yaml(read_text(path, what), str(path)) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path} must hold a mapping of keys to values")
    return data


def sections(data: dict, env: str, obs: str, where: str = "the hyperparameter file") -> dict:
    """Merge the ``default``, ``<env>`` and ``<env>/<obs>`` sections of an RL-Zoo-style file.

    A file with none of these sections is taken as one flat section.
    """
    keyed = {"default", env, f"{env}/{obs}"} | set(ENVS) | {k for k in data if "/" in str(k)}
    if not any(k in keyed for k in data):
        return dict(data)
    names = ["default", *ENVS]
    names += [f"{e}/{o}" for e in ENVS for o in OBS_LAYOUTS]
    for key in data:
        if key not in names:
            raise unknown_key(key, names, where, what="section")
    merged: dict = {}
    for key in ("default", env, f"{env}/{obs}"):
        section = data.get(key) or {}
        if not isinstance(section, dict):
            raise ConfigError(f"section {key!r} in {where} must be a mapping of keys to values")
        merged.update(section)
    return merged


def bundled_hparams(algo: str) -> Path:
    """The bundled RL-Zoo-style hyperparameter file of ``algo`` (may be absent: defaults only)."""
    return HPARAMS_DIR / f"{algo}.yaml"


def bundled_obs(algo: str, env: str) -> str:
    """The observation layout ``algo``'s bundled hyperparameters pick for ``env`` (else paper)."""
    path = bundled_hparams(algo)
    data = load_yaml(path) if path.exists() else {}
    return sections(data, env, "paper", str(path)).get("obs", "paper")


def split(
    values: dict, algo_config, where: str = "the overrides", algo: str = ""
) -> tuple[dict, dict, dict]:
    """Split flat keys into run-config, env-option and algorithm-config values.

    A key that another JAX algorithm reads but ``algo`` does not is refused naming both.
    """
    run_keys = {f.name for f in dataclasses.fields(RunConfig)}
    algo_keys = {f.name for f in dataclasses.fields(algo_config)}
    run, env, algo_vals = {}, {}, {}
    for key, value in values.items():
        if key in run_keys:
            run[key] = value
        elif key in ENV_OPTION_KEYS:
            env[key] = value
        elif key in algo_keys:
            algo_vals[key] = value
        elif readers := _readers(key):
            raise ConfigError(
                f"{algo or type(algo_config).__name__} does not read {key} (in {where}); "
                f"only {', '.join(readers)} do: remove the key",
                key=key,
            )
        else:
            raise unknown_key(key, run_keys | set(ENV_OPTION_KEYS) | algo_keys, where)
    return run, env, algo_vals


def _readers(key: str) -> list[str]:
    """The JAX algorithms whose config has the field ``key``."""
    from train import algos

    return [
        name
        for name in algos.jax_names()
        if key in {f.name for f in dataclasses.fields(algos.trainer_class(name).Config)}
    ]


Layer = tuple[str, dict]
"""One override layer: where its values came from (a file, ``--set``) and the values."""


def resolve(
    algo_config_cls, run: RunConfig, overrides: list[dict | Layer], env_name: str, obs: str
):
    """Resolve and validate the run and algorithm configs from the bundled YAML and
    ``overrides`` (dicts, or ``(where, dict)`` layers whose source errors then name).

    On the CPU platform (``run.platform``, or a layer's ``platform`` key; ``auto`` detects it)
    the algorithm's CPU profile (``train.platform.CPU_PROFILE``) applies after the bundled file.
    """
    layers = [
        o if isinstance(o, tuple) else (f"override layer {i + 1}", o)
        for i, o in enumerate(overrides)
    ]
    for where, values in layers:
        if not isinstance(values, dict):
            raise ConfigError(f"{where} must hold a mapping of keys to values")
        for key in ("algo", "env"):
            if key in values and values[key] != getattr(run, key):
                raise ConfigError(
                    f"{key}={shorten(values[key])} in {where} differs from the run's "
                    f"{getattr(run, key)!r}: choose it with --{key} instead",
                    key=key,
                )
    chosen = run.platform
    for where, values in layers:
        if "platform" in values:
            chosen = _coerce("platform", values["platform"], str, where)
            validate(dataclasses.replace(run, platform=chosen), {"platform": where}, "run config")
    resolved_platform = platform.resolve(chosen)
    bundled = bundled_hparams(run.algo)
    label = f"train/hparams/{bundled.name}"
    data = load_yaml(bundled) if bundled.exists() else {}
    first = [(label, sections(data, env_name, obs, label))] if data else []
    if resolved_platform == "cpu" and platform.cpu_settings(run.algo, env_name):
        first.append((platform.PROFILE_SOURCE, platform.cpu_settings(run.algo, env_name)))
    algo_cfg = algo_config_cls()
    origin: dict = {}
    for where, values in first + layers:
        run_vals, env_vals, algo_vals = split(values, algo_cfg, where, run.algo)
        run = apply(run, run_vals, where, origin)
        if env_vals:
            origin.update(dict.fromkeys(env_vals, where))
            run = dataclasses.replace(run, env_options={**run.env_options, **env_vals})
        algo_cfg = apply(algo_cfg, algo_vals, where, origin)
    run = dataclasses.replace(run, platform=resolved_platform)
    validate(run, origin, "run config")
    validate(algo_cfg, origin, f"{run.algo} config")
    try:  # fail early on a bad env name or option
        env_config(run.env, **run.env_kwargs())
    except ConfigError as exc:
        if exc.key in origin:
            raise ConfigError(f"{exc} (from {origin[exc.key]})", key=exc.key) from None
        raise
    return run, algo_cfg


def parse_set(items: list[str]) -> dict:
    """``["lr=0.001", "hidden=64,64"]`` -> dict; values parsed as YAML scalars."""
    out = {}
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set expects key=value, got {shorten(item)}")
        key, value = item.split("=", 1)
        if not key.strip() or not value.strip():
            raise ConfigError(f"--set expects key=value with both parts, got {shorten(item)}")
        try:
            out[key.strip()] = parse_yaml(value, f"--set {shorten(item)}")
        except ConfigError as exc:
            raise ConfigError(
                f"{exc}; quote strings, write lists as [64, 64]", key=key.strip()
            ) from None
    return out


STORAGE_EXAMPLE = "sqlite:///runs/tune/study.db or postgresql://user:password@host/dbname"


def check_storage(url: str) -> str:
    """``url`` if it is a usable Optuna RDB storage URL, else a ConfigError saying why.

    Checks the syntax, the database kind and its Python driver, and for SQLite that the path is a
    file (not a directory, not in-memory: ``--workers`` share the study through it).
    """
    from sqlalchemy.engine import make_url
    from sqlalchemy.exc import ArgumentError

    try:
        parsed = make_url(url)
    except (ArgumentError, ValueError, TypeError):
        raise ConfigError(
            f"--storage {url!r} is not a database URL; use e.g. {STORAGE_EXAMPLE}", key="storage"
        ) from None
    kinds = ("sqlite", "postgresql", "mysql")
    backend = parsed.get_backend_name()
    if backend not in kinds:
        raise ConfigError(
            f"--storage {url!r}: unsupported database {backend!r}{did_you_mean(backend, kinds)}; "
            f"choose one of {', '.join(kinds)} (e.g. {STORAGE_EXAMPLE})",
            key="storage",
        )
    if backend != "sqlite" and not parsed.host:
        raise ConfigError(
            f"--storage {url!r} names no host; use e.g. {STORAGE_EXAMPLE}", key="storage"
        )
    try:
        dialect = parsed.get_dialect()
        getattr(dialect, "import_dbapi", getattr(dialect, "dbapi", None))()
    except (ArgumentError, ImportError) as exc:
        raise ConfigError(
            f"--storage {url!r}: the Python driver of {parsed.drivername} is not installed "
            f"({exc}); install it (postgresql://: pip install psycopg) or use sqlite:///FILE",
            key="storage",
        ) from None
    if backend == "sqlite":
        database = parsed.database or ""
        if database in ("", ":memory:"):
            raise ConfigError(
                f"--storage {url!r} is an in-memory SQLite database, lost when the command ends "
                "and not shared by --workers; give a file: sqlite:///runs/tune/study.db",
                key="storage",
            )
        if Path(database).is_dir():
            raise ConfigError(
                f"--storage {url!r} names a directory; give a file in it: "
                f"sqlite:///{Path(database) / 'study.db'}",
                key="storage",
            )
        folder = Path(database).resolve().parent
        while not folder.exists():
            folder = folder.parent
        if not os.access(folder, os.W_OK):
            raise ConfigError(
                f"--storage {url!r}: cannot create the database under {folder} (not writable)",
                key="storage",
            )
    return url


def check_flags(values: dict, rules: dict[str, Rule]) -> None:
    """Check command-line values (``values[name]``, None: not given) that bypass the configs."""
    for name, rule in rules.items():
        value = values.get(name)
        if value is not None and not rule.admits(value):
            flag = "--" + name.replace("_", "-")
            raise ConfigError(f"{flag} {value} is not allowed: {flag} must be {rule.allowed()}")
