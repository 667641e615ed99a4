"""The exported policy file (docs/reference.md#policy-file) and its NumPy-only forward pass.

One ``.npz`` per agent, loadable without pickle:

* ``hidden_<i>/kernel``, ``hidden_<i>/bias``, ``output/kernel``, ``output/bias``: the MLP that
  maps a normalized observation to the pre-squash action mean (``kernel`` is in×out);
* ``obs_mean``, ``obs_var``: running observation statistics (zeros/ones when unused);
* ``meta``: a JSON string (0-d unicode array) holding the format name and version, the
  activation, the squash, the observation layout, the env settings the agent was trained for,
  the algorithm, the seed and training metrics.

JAX trainers and SB3 agents both write this format; ``load_policy`` refuses files of another
format, version, env or observation layout with a message that names the mismatch.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hardware.observation import SIZES, policy_input

FORMAT = "mjx-reach-policy"
FORMAT_VERSION = 1


class PolicyFileError(ValueError):
    """A policy file that cannot be used here: wrong format, version, env or layout."""


@dataclass(frozen=True)
class Elementwise:
    """An activation or squash of the policy format: called, its NumPy meaning (the robot's
    forward pass); ``jax_name`` names the ``jax.nn`` function that computes the same thing,
    which training's networks and the JAX forward pass of policy files call
    (``mjx_reach.activations``)."""

    numpy: Callable[[np.ndarray], np.ndarray]
    jax_name: str

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.numpy(x)


def _silu(x):
    return x / (1.0 + np.exp(-x))


ACTIVATIONS = {
    "tanh": Elementwise(np.tanh, "tanh"),
    "relu": Elementwise(lambda x: np.maximum(x, 0.0), "relu"),
    "elu": Elementwise(lambda x: np.where(x > 0, x, np.expm1(np.minimum(x, 0.0))), "elu"),
    "silu": Elementwise(_silu, "silu"),
    "swish": Elementwise(_silu, "silu"),
    "identity": Elementwise(lambda x: x, "identity"),
}
"""The one activation table: every hidden-layer activation a policy file or a trainer config
may name (docs/reference.md#policy-file)."""
SQUASHES = {
    "tanh": Elementwise(np.tanh, "tanh"),
    "clip": Elementwise(lambda x: np.clip(x, -1.0, 1.0), "hard_tanh"),
}
"""The output squashes to [-1, 1]: ``tanh`` (off-policy actors), ``clip`` (on-policy means)."""


def activation(name: str) -> Elementwise:
    """The activation called ``name``; an unknown name is one error listing the known ones."""
    return _lookup(ACTIVATIONS, "activation", name)


def squash(name: str) -> Elementwise:
    """The squash called ``name``; an unknown name is one error listing the known ones."""
    return _lookup(SQUASHES, "squash", name)


def _lookup(table: dict, what: str, name: str) -> Elementwise:
    if name not in table:
        raise PolicyFileError(f"unknown {what} {name!r}; known: {', '.join(sorted(table))}")
    return table[name]


@dataclass(frozen=True)
class Policy:
    """A loaded policy: ``act(obs)`` gives deterministic actions in [-1, 1]."""

    layers: tuple[tuple[np.ndarray, np.ndarray], ...]
    obs_mean: np.ndarray
    obs_var: np.ndarray
    meta: dict

    @property
    def obs_size(self) -> int:
        return int(self.layers[0][0].shape[0])

    @property
    def action_size(self) -> int:
        return int(self.layers[-1][0].shape[1])

    @property
    def env(self) -> dict:
        return self.meta["env"]

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        norm = self.meta["obs_norm"]
        if not norm["enabled"]:
            return obs
        z = (obs - self.obs_mean) / np.sqrt(self.obs_var + norm["eps"])
        return np.clip(z, -norm["clip"], norm["clip"])

    def act(self, obs) -> np.ndarray:
        """Deterministic action(s) for one observation (obs_size,) or a batch (n, obs_size).

        A Gymnasium dict observation is read as the policy's layout reads it
        (``hardware.observation.policy_input``); an array is taken as that input already.
        """
        if isinstance(obs, dict):
            obs = policy_input(self.meta["obs_layout"], obs)
        x = np.asarray(obs, dtype=np.float64)
        if x.shape[-1] != self.obs_size:
            raise ValueError(
                f"observation has {x.shape[-1]} values but this policy takes {self.obs_size} "
                f"(layout {self.meta['obs_layout']!r}); build it with hardware.observation"
            )
        x = self.normalize(x)
        hidden = activation(self.meta["activation"])
        for kernel, bias in self.layers[:-1]:
            x = hidden(x @ kernel + bias)
        kernel, bias = self.layers[-1]
        return squash(self.meta["squash"])(x @ kernel + bias)


def save_policy(path, layers, obs_mean, obs_var, meta: dict) -> Path:
    """Write a policy file, whole or not at all (a temporary file renamed over ``path``).
    ``layers`` is a list of (kernel, bias) pairs, output layer last."""
    missing = {"activation", "squash", "obs_layout", "obs_norm", "env", "algorithm"} - set(meta)
    if missing:
        raise ValueError(f"policy meta lacks {sorted(missing)}")
    activation(meta["activation"])  # known names only: one error naming the table
    squash(meta["squash"])
    meta = {"format": FORMAT, "format_version": FORMAT_VERSION, **meta}
    arrays = {}
    for i, (kernel, bias) in enumerate(layers):
        name = "output" if i == len(layers) - 1 else f"hidden_{i}"
        arrays[f"{name}/kernel"] = np.asarray(kernel, dtype=np.float64)
        arrays[f"{name}/bias"] = np.asarray(bias, dtype=np.float64)
    arrays["obs_mean"] = np.asarray(obs_mean, dtype=np.float64)
    arrays["obs_var"] = np.asarray(obs_var, dtype=np.float64)
    arrays["meta"] = np.array(json.dumps(meta, default=_json_default))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    try:  # whole or not at all: a failed write (disk full) leaves the previous file
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _json_default(value):
    if isinstance(value, np.generic | np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def load_policy(path, *, env: str | None = None, obs_layout: str | None = None) -> Policy:
    """Load and fully check a policy file; with ``env``/``obs_layout`` given, refuse a file
    trained for others. Every refusal is one ``PolicyFileError`` line naming the problem."""
    path = Path(path)
    if not path.is_file():
        raise PolicyFileError(f"no policy file at {path}")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except Exception as exc:  # noqa: BLE001 - a truncated, foreign or pickled file
        raise PolicyFileError(f"{path} is not a readable .npz policy file: {exc}") from None
    raw = sorted(k for k, v in arrays.items() if not isinstance(v, np.ndarray))
    if raw:
        raise PolicyFileError(
            f"{path}: zip member(s) {raw} are not .npy arrays (each member must be "
            "NAME.npy, as numpy.savez writes it): not an mjx-reach policy file"
        )
    meta = _meta(path, arrays)
    if env is not None and meta["env"].get("name") != env:
        raise PolicyFileError(
            f"{path} was trained on {meta['env'].get('name')!r}, not {env!r}: pick a policy "
            f"for {env} or run the env it was made for"
        )
    if obs_layout is not None and meta["obs_layout"] != obs_layout:
        raise PolicyFileError(
            f"{path} expects the {meta['obs_layout']!r} observation layout, not {obs_layout!r}"
        )
    layers, obs_mean, obs_var = _arrays(path, arrays, meta)
    return Policy(layers, obs_mean, obs_var, meta)


LAYER_KEY = re.compile(r"^(hidden_(0|[1-9][0-9]*)|output)/(kernel|bias)$")
MAX_ABS = 1e6
"""Largest magnitude accepted in any array: trained weights and statistics are far smaller;
beyond it a forward pass is one step from overflow."""
MAX_EPISODE = 10_000
MAX_META_DEPTH = 16
"""Deepest nesting of lists/objects accepted in ``meta`` (ours is 3 deep); a deeper document
is corrupt or hostile, and Python's JSON parser fails past about 1000 levels."""
MAX_META_CHARS = 1_000_000


def _depth(value) -> int:
    """Nesting depth of a parsed JSON value (iterative: no recursion limit to hit)."""
    deepest, stack = 0, [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if isinstance(item, dict | list):
            deepest = max(deepest, depth)
            children = item.values() if isinstance(item, dict) else item
            stack.extend((c, depth + 1) for c in children)
    return deepest


def _meta(path: Path, arrays: dict) -> dict:
    """The checked ``meta`` entry: format, version, activation, squash, layout, norm, env."""
    raw = arrays.get("meta")
    if raw is None:
        raise PolicyFileError(f"{path} has no 'meta' entry: not an mjx-reach policy file")
    if raw.shape != () or raw.dtype.kind != "U":
        raise PolicyFileError(
            f"{path}: 'meta' must be one JSON string, not {raw.dtype} {raw.shape}"
        )
    text = str(raw)
    if len(text) > MAX_META_CHARS:
        raise PolicyFileError(f"{path}: 'meta' is {len(text)} characters, over {MAX_META_CHARS}")
    try:
        meta = json.loads(text)
    except ValueError as exc:
        raise PolicyFileError(f"{path}: 'meta' is not valid JSON ({exc})") from None
    except RecursionError:
        raise PolicyFileError(f"{path}: 'meta' is nested too deeply to parse") from None
    if _depth(meta) > MAX_META_DEPTH:
        raise PolicyFileError(
            f"{path}: 'meta' is nested {_depth(meta)} levels deep, over {MAX_META_DEPTH}: "
            "not an mjx-reach policy file"
        )
    if not isinstance(meta, dict):
        raise PolicyFileError(f"{path}: 'meta' must be a JSON object, not {type(meta).__name__}")
    if meta.get("format") != FORMAT:
        raise PolicyFileError(f"{path} is a {meta.get('format')!r} file, not {FORMAT!r}")
    if meta.get("format_version") != FORMAT_VERSION or isinstance(meta["format_version"], bool):
        raise PolicyFileError(
            f"{path} has format version {meta.get('format_version')!r}, this reader reads "
            f"version {FORMAT_VERSION}: re-export the policy with this version of mjx-reach"
        )
    for key, known in (
        ("activation", ACTIVATIONS),
        ("squash", SQUASHES),
        ("obs_layout", SIZES),
    ):
        if meta.get(key) not in known:
            raise PolicyFileError(f"{path}: meta {key} = {meta.get(key)!r}; known: {sorted(known)}")
    if not isinstance(meta.get("algorithm"), str):
        raise PolicyFileError(f"{path}: meta lacks the 'algorithm' name (a string)")
    norm = meta.get("obs_norm")
    if not isinstance(norm, dict) or not isinstance(norm.get("enabled"), bool):
        raise PolicyFileError(f"{path}: meta obs_norm must be {{enabled: bool, eps, clip}}")
    for key in ("eps", "clip"):
        if not _positive(norm.get(key)):
            raise PolicyFileError(
                f"{path}: meta obs_norm.{key} = {norm.get(key)!r} must be a finite number > 0"
            )
    _env(path, meta.get("env"))
    return meta


def _positive(value) -> bool:
    return (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and (math.isfinite(value) and value > 0)
    )


def _env(path: Path, env) -> None:
    """The env settings the runner relies on: name, goal mode, episode length, scale, stop."""
    if not isinstance(env, dict):
        raise PolicyFileError(f"{path}: meta has no 'env' settings (an object): re-export it")
    if not isinstance(env.get("name"), str):
        raise PolicyFileError(f"{path}: meta env.name = {env.get('name')!r} must be a string")
    if env.get("goal") not in ("fixed", "random"):
        raise PolicyFileError(f"{path}: meta env.goal = {env.get('goal')!r}, not fixed or random")
    steps = env.get("episode_length", 100)
    if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= MAX_EPISODE:
        raise PolicyFileError(
            f"{path}: meta env.episode_length = {steps!r} must be a whole number in "
            f"1..{MAX_EPISODE}"
        )
    scale = env.get("action_scale", 1.0)
    if not _positive(scale) or scale > 1.0:
        raise PolicyFileError(f"{path}: meta env.action_scale = {scale!r} must lie in (0, 1]")
    if not isinstance(env.get("termination", True), bool):
        raise PolicyFileError(
            f"{path}: meta env.termination = {env['termination']!r} must be true or false"
        )
    for key in (
        "action_bounds",
        "target_low",
        "target_high",
        "workspace_low",
        "workspace_high",
        "goal_low",
        "goal_high",
        "fixed_goal",
        "reset_pose",
    ):
        value = env.get(key)
        if value is None:
            continue
        if not isinstance(value, list | tuple) or not all(_finite(v) for v in value):
            raise PolicyFileError(f"{path}: meta env.{key} = {value!r} must be a list of numbers")


def _finite(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _arrays(path: Path, arrays: dict, meta: dict):
    """Check every array's name, dtype, shape chain and values; the layers and statistics."""
    unknown = sorted(
        k for k in arrays if k not in ("meta", "obs_mean", "obs_var") and not LAYER_KEY.match(k)
    )
    if unknown:
        raise PolicyFileError(f"{path}: unknown entries {unknown}: not an mjx-reach policy file")
    for key in ("obs_mean", "obs_var", "output/kernel", "output/bias"):
        if key not in arrays:
            raise PolicyFileError(f"{path} lacks '{key}': re-export the policy")
    hidden = sorted(int(k.split("/")[0][7:]) for k in arrays if k.startswith("hidden_"))
    n_hidden = len(set(hidden))
    if sorted(set(hidden)) != list(range(n_hidden)) or hidden != sorted(list(range(n_hidden)) * 2):
        raise PolicyFileError(
            f"{path}: hidden layers must be hidden_0..hidden_N, each with kernel and bias; "
            f"found {sorted(k for k in arrays if k.startswith('hidden_'))}"
        )
    for key, value in arrays.items():
        if key == "meta":
            continue
        if value.dtype.kind != "f":
            raise PolicyFileError(f"{path}: '{key}' has dtype {value.dtype}, not floating point")
        if not np.all(np.isfinite(value)):
            raise PolicyFileError(f"{path}: '{key}' holds NaN or infinite values")
        if value.size and np.max(np.abs(value)) > MAX_ABS:
            raise PolicyFileError(
                f"{path}: '{key}' holds values up to {np.max(np.abs(value)):.3g}, beyond "
                f"{MAX_ABS:g}: the file is corrupt or the training diverged"
            )
    names = [f"hidden_{i}" for i in range(n_hidden)] + ["output"]
    size = SIZES[meta["obs_layout"]]
    layers = []
    for name in names:
        kernel = arrays[f"{name}/kernel"].astype(np.float64)
        bias = arrays[f"{name}/bias"].astype(np.float64)
        if kernel.ndim != 2 or bias.ndim != 1 or kernel.shape[1] != bias.shape[0]:
            raise PolicyFileError(
                f"{path}: {name} has kernel {kernel.shape} and bias {bias.shape}; "
                f"a layer needs kernel (in, out) and bias (out,)"
            )
        if kernel.shape[1] == 0:
            raise PolicyFileError(f"{path}: {name} has no units (kernel {kernel.shape})")
        if kernel.shape[0] != size:
            what = "observation values" if name == names[0] else "outputs of the layer before"
            raise PolicyFileError(
                f"{path}: {name}/kernel takes {kernel.shape[0]} inputs, but there are {size} "
                f"{what} ({meta['obs_layout']!r} layout)"
            )
        layers.append((kernel, bias))
        size = kernel.shape[1]
    obs_mean = arrays["obs_mean"].astype(np.float64)
    obs_var = arrays["obs_var"].astype(np.float64)
    n = layers[0][0].shape[0]
    if obs_mean.shape != (n,) or obs_var.shape != (n,):
        raise PolicyFileError(
            f"{path}: obs_mean {obs_mean.shape} and obs_var {obs_var.shape} must both be ({n},)"
        )
    if np.any(obs_var < 0):
        raise PolicyFileError(f"{path}: obs_var has negative entries: a variance is >= 0")
    return tuple(layers), obs_mean, obs_var
