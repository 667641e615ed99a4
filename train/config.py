"""Typed run configuration, resolved from defaults, RL-Zoo-style YAML files and the CLI.

Precedence (later wins): dataclass defaults < ``train/hparams/<algo>.yaml`` (``default``, then
``<env>``, then ``<env>/<obs>`` sections, then on a CPU its ``cpu`` section) < a user
``--hparams`` file (same layout, or flat) < CLI flags and ``--set key=value``. Every value is
checked when read (``Check``): a bad one raises ``ConfigError`` naming the key, the value, what
is allowed and the layer it came from.
"""

from __future__ import annotations

import dataclasses
import math
import os
import typing
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from hardware.policy import ACTIVATIONS
from mjx_reach.errors import ConfigError, did_you_mean, shorten, unknown_key
from mjx_reach.registry import ENVS, env_config
from mjx_reach.task import OBS_LAYOUTS, ReachConfig
from train import her, platform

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
    checkpoint_interval_s: float = 30.0  # and at least this many seconds (0: every such chunk)
    platform: str = "auto"  # "auto" | "cpu" | "gpu": which bundled scale (train.platform)

    def env_kwargs(self) -> dict:
        return {"obs": self.obs, **self.env_options}

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Check:
    """What one option accepts: a range (each end open or closed) or a set of choices.

    Declare one beside a config field (``field(default=..., metadata={"check": Check(...)})``)
    or rely on ``CHECKS``, which covers option names every algorithm shares. ``nonempty`` and
    ``low``/``high`` apply to each element of a tuple field (``hidden``).
    """

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple = ()
    nonempty: bool = False
    optional: bool = False  # None is allowed (SB3 keywords such as target_kl)

    def allowed(self) -> str:
        if self.choices:
            return "one of " + ", ".join(map(str, self.choices))
        parts = []
        if self.low is not None:
            parts.append(f"{'>' if self.low_open else '>='} {self.low:g}")
        if self.high is not None:
            parts.append(f"{'<' if self.high_open else '<='} {self.high:g}")
        return " and ".join(parts) or "any finite value"

    def accepts(self, value) -> bool:
        if value is None:
            return self.optional
        if self.choices:
            return value in self.choices
        values = tuple(value) if isinstance(value, tuple | list) else (value,)
        if self.nonempty and not values:
            return False
        for v in values:
            if isinstance(v, str | bool):
                continue
            if not isinstance(v, int | float) or not math.isfinite(v):
                return False
            if self.low is not None and (v <= self.low if self.low_open else v < self.low):
                return False
            if self.high is not None and (v >= self.high if self.high_open else v > self.high):
                return False
        return True


def at_least(low: float) -> Check:
    return Check(low=low)


def positive() -> Check:
    return Check(low=0, low_open=True)


def fraction(low_open: bool = False, high_open: bool = False) -> Check:
    """A value in [0, 1], with either end optionally excluded."""
    return Check(low=0, high=1, low_open=low_open, high_open=high_open)


def one_of(*choices) -> Check:
    return Check(choices=choices)


_COUNTS = (
    "num_envs",
    "rollout_len",
    "minibatches",
    "epochs",
    "updates_per_chunk",
    "iterations_per_chunk",
    "collect_steps",
    "grad_steps",
    "buffer_size",
    "batch_size",
    "n_critics",
    "policy_delay",
    "seeds",
    "total_steps",
    "eval_episodes",
    "checkpoint_every",
    "log_every",
    "n_steps",
    "n_epochs",
    "gradient_steps",
    "train_freq",
    "n_critic_updates",
    "cg_max_steps",
    "line_search_max_iter",
    "target_update_interval",
    "sub_sampling_factor",
    "cg_iters",
    "line_search_steps",
    "vf_epochs",
    "vf_minibatches",
    "inverse_every",
    "inverse_iters",
)
_RATES = (
    "learning_rate",
    "actor_lr",
    "critic_lr",
    "alpha_lr",
    "clip_eps",
    "clip_range",
    "max_grad_norm",
    "init_alpha",
    "reward_scale",
    "cg_damping",
    "rms_prop_eps",
    "max_kl",
    "damping",
)
_NON_NEGATIVE = (
    "seed",
    "learning_starts",
    "her_k",
    "vf_coef",
    "ent_coef",
    "exploration_noise",
    "target_noise",
    "noise_clip",
    "action_noise_std",
    "n_sampled_goal",
    "total_updates",
    "action_l2",
    "checkpoint_interval_s",
)
CHECKS: dict[str, Check] = {
    **{name: at_least(1) for name in _COUNTS},
    **{name: positive() for name in _RATES},
    **{name: at_least(0) for name in _NON_NEGATIVE},
    "gamma": fraction(low_open=True),
    "gae_lambda": fraction(),
    "tau": fraction(low_open=True),
    "noise_correlation": fraction(high_open=True),
    "line_search_shrinking_factor": fraction(low_open=True, high_open=True),
    "line_search_shrink": fraction(low_open=True, high_open=True),
    "stats_decay": fraction(high_open=True),
    "momentum": fraction(high_open=True),
    "optimizer": one_of("rmsprop", "adam"),
    "hidden": Check(low=1, nonempty=True),
    "activation": one_of(*ACTIVATIONS),
    "lr_schedule": one_of("linear", "constant"),
    "her_strategy": one_of(*her.STRATEGIES),
    "goal_selection_strategy": one_of(*her.STRATEGIES),
    "backend": one_of("mujoco", "pybullet"),
    "platform": one_of(*platform.PLATFORMS),
    "obs": one_of(*OBS_LAYOUTS),
    "target_kl": Check(low=0, low_open=True, optional=True),
}
"""Constraints by option name, for every config that has a field of that name; a field's own
``metadata["check"]`` and a config class's ``CHECKS`` dict take precedence."""


def check_of(cls, f: dataclasses.Field) -> Check | None:
    if "check" in f.metadata:
        return f.metadata["check"]
    own = getattr(cls, "CHECKS", None)
    if isinstance(own, dict) and f.name in own:
        return own[f.name]
    return CHECKS.get(f.name)


def validate(obj, origin: dict | None = None, what: str = "config"):
    """Check every field of dataclass ``obj`` against its constraint, then the constraints
    between fields; returns ``obj``.

    Float fields must be finite even without a constraint. ``origin`` maps a key to where its
    value came from (a file, ``--set``), named in the error.
    """
    origin = origin or {}
    for f in dataclasses.fields(obj):
        _check_field(obj, f, origin, what)
    _check_together(obj, origin, what)
    return obj


def _check_field(obj, f: dataclasses.Field, origin: dict, what: str) -> None:
    value = getattr(obj, f.name)
    check = check_of(type(obj), f)
    where = f" (from {origin[f.name]})" if f.name in origin else ""
    if check is None:
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(
                f"{f.name}={shorten(value)} in the {what} must be a finite number{where}",
                key=f.name,
            )
        return
    if not check.accepts(value):
        shown = list(value) if isinstance(value, tuple) else value
        hint = did_you_mean(value, check.choices) if check.choices else ""
        rule = check.allowed()
        if isinstance(value, tuple):
            rule = f"a {'non-empty ' if check.nonempty else ''}list of values {rule}"
        raise ConfigError(
            f"{f.name}={shorten(shown)} in the {what} is not allowed: {f.name} must be "
            f"{rule}{hint}{where}",
            key=f.name,
        )


def _check_together(obj, origin: dict, what: str) -> None:
    """Constraints between fields that several algorithms share."""
    names = {f.name for f in dataclasses.fields(obj)}

    def fail(keys, message):
        where = sorted({origin[k] for k in keys if k in origin})
        src = f" (from {', '.join(where)})" if where else ""
        raise ConfigError(f"{message} in the {what}{src}", key=keys[0])

    if {"num_envs", "rollout_len", "minibatches"} <= names:
        batch = obj.num_envs * obj.rollout_len
        if batch % obj.minibatches:
            fail(
                ("minibatches", "num_envs", "rollout_len"),
                f"minibatches={obj.minibatches} must divide num_envs*rollout_len={batch} "
                f"({obj.num_envs}*{obj.rollout_len})",
            )
    if {"grad_steps", "policy_delay"} <= names and obj.grad_steps % obj.policy_delay:
        fail(
            ("policy_delay", "grad_steps"),
            f"policy_delay={obj.policy_delay} must divide grad_steps={obj.grad_steps}",
        )
    refresh = {"inverse_every", "updates_per_chunk"}
    if refresh <= names and obj.updates_per_chunk % obj.inverse_every:
        fail(
            ("inverse_every", "updates_per_chunk"),
            f"inverse_every={obj.inverse_every} must divide updates_per_chunk="
            f"{obj.updates_per_chunk} (K-FAC's inverses are refreshed at fixed updates of a chunk)",
        )
    if {"buffer_size", "num_envs"} <= names and obj.buffer_size < obj.num_envs:
        fail(
            ("buffer_size", "num_envs"),
            f"buffer_size={obj.buffer_size} must be at least num_envs={obj.num_envs}",
        )
    if {"n_steps", "num_envs", "batch_size"} <= names and obj.n_steps * obj.num_envs < 2:
        fail(("n_steps", "num_envs"), "n_steps*num_envs must be at least 2 (SB3 PPO/TRPO)")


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
    for key in values:
        if key not in names:
            raise unknown_key(key, names, where)
    if origin is not None:
        origin.update(dict.fromkeys(values, where))
    coerced = {k: _coerce(k, v, hints[k], where) for k, v in values.items()}
    new = dataclasses.replace(obj, **coerced)
    name = type(new).__name__.removesuffix("Config")
    what = "run config" if isinstance(new, RunConfig) else f"{name} config"
    for f in dataclasses.fields(new):
        if f.name in values:  # each value as it is read; ``validate`` checks the whole
            _check_field(new, f, {f.name: where}, what)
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

    A file with none of these sections is taken as one flat section. A ``cpu`` section (same
    layout) holds the CPU profile (``train.platform``) and is not merged here.
    """
    keyed = {"default", env, f"{env}/{obs}"} | set(ENVS) | {k for k in data if "/" in str(k)}
    if not any(k in keyed for k in data):
        return dict(data)
    names = ["default", platform.CPU_SECTION, *ENVS]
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


def split(values: dict, algo_config, where: str = "the overrides") -> tuple[dict, dict, dict]:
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
            raise unknown_key(key, run_keys | set(ENV_OPTION_KEYS) | algo_keys, where)
    return run, env, algo


Layer = tuple[str, dict]
"""One override layer: where its values came from (a file, ``--set``) and the values."""


def resolve(
    algo_config_cls, run: RunConfig, overrides: list[dict | Layer], env_name: str, obs: str
):
    """Resolve and validate the run and algorithm configs from the bundled YAML and
    ``overrides`` (dicts, or ``(where, dict)`` layers whose source errors then name).

    On the CPU platform (``run.platform``, or a layer's ``platform`` key; ``auto`` detects it)
    the bundled file's ``cpu`` section applies after its other sections.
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
    bundled = HPARAMS_DIR / f"{run.algo}.yaml"
    label = f"train/hparams/{bundled.name}"
    data = load_yaml(bundled) if bundled.exists() else {}
    first = [(label, sections(data, env_name, obs, label))] if data else []
    if resolved_platform == "cpu" and data.get(platform.CPU_SECTION):
        cpu_label = f"{label} ({platform.CPU_SECTION} section)"
        cpu = data[platform.CPU_SECTION]
        if not isinstance(cpu, dict):
            raise ConfigError(f"section 'cpu' in {label} must be a mapping of keys to values")
        first.append((cpu_label, sections(cpu, env_name, obs, cpu_label)))
    algo_cfg = algo_config_cls()
    origin: dict = {}
    for where, values in first + layers:
        run_vals, env_vals, algo_vals = split(values, algo_cfg, where)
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


def check_flags(args, checks: dict[str, Check]) -> None:
    """Check parsed command-line flags (``args.<name>``) that bypass the configs."""
    for name, check in checks.items():
        value = getattr(args, name, None)
        if value is not None and not check.accepts(value):
            flag = "--" + name.replace("_", "-")
            raise ConfigError(f"{flag} {value} is not allowed: {flag} must be {check.allowed()}")
