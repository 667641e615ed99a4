"""The exported policy file (SPEC §5) and its NumPy-only forward pass.

One ``.npz`` per agent, loadable without pickle:

* ``hidden_<i>/kernel``, ``hidden_<i>/bias``, ``output/kernel``, ``output/bias``: the MLP that
  maps a normalised observation to the pre-squash action mean (``kernel`` is in×out);
* ``obs_mean``, ``obs_var``: running observation statistics (zeros/ones when unused);
* ``meta``: a JSON string (0-d unicode array) holding the format name and version, the
  activation, the squash, the observation layout, the env settings the agent was trained for,
  the algorithm, the seed and training metrics.

JAX trainers and SB3 agents both write this format; ``load_policy`` refuses files of another
format, version, env or observation layout with a message that names the mismatch.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

FORMAT = "mjx-reach-policy"
FORMAT_VERSION = 1

ACTIVATIONS = {
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, 0.0),
    "elu": lambda x: np.where(x > 0, x, np.expm1(np.minimum(x, 0.0))),
    "silu": lambda x: x / (1.0 + np.exp(-x)),
    "swish": lambda x: x / (1.0 + np.exp(-x)),
    "identity": lambda x: x,
}
SQUASHES = {"tanh": np.tanh, "clip": lambda x: np.clip(x, -1.0, 1.0)}


class PolicyFileError(ValueError):
    """A policy file that cannot be used here: wrong format, version, env or layout."""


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

    def normalise(self, obs: np.ndarray) -> np.ndarray:
        norm = self.meta["obs_norm"]
        if not norm["enabled"]:
            return obs
        z = (obs - self.obs_mean) / np.sqrt(self.obs_var + norm["eps"])
        return np.clip(z, -norm["clip"], norm["clip"])

    def act(self, obs) -> np.ndarray:
        """Deterministic action(s) for one observation (obs_size,) or a batch (n, obs_size)."""
        x = np.asarray(obs, dtype=np.float64)
        if x.shape[-1] != self.obs_size:
            raise ValueError(
                f"observation has {x.shape[-1]} values but this policy takes {self.obs_size} "
                f"(layout {self.meta['obs_layout']!r}); build it with hardware.observation"
            )
        x = self.normalise(x)
        act = ACTIVATIONS[self.meta["activation"]]
        for kernel, bias in self.layers[:-1]:
            x = act(x @ kernel + bias)
        kernel, bias = self.layers[-1]
        return SQUASHES[self.meta["squash"]](x @ kernel + bias)


def save_policy(path, layers, obs_mean, obs_var, meta: dict) -> Path:
    """Write a policy file. ``layers`` is a list of (kernel, bias) pairs, output layer last."""
    missing = {"activation", "squash", "obs_layout", "obs_norm", "env", "algorithm"} - set(meta)
    if missing:
        raise ValueError(f"policy meta lacks {sorted(missing)}")
    unknown_act = meta["activation"] not in ACTIVATIONS
    if unknown_act or meta["squash"] not in SQUASHES:
        raise ValueError(
            f"activation must be one of {sorted(ACTIVATIONS)}, squash of {sorted(SQUASHES)}"
        )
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
    with open(path, "wb") as f:
        np.savez(f, **arrays)
    return path


def _json_default(value):
    if isinstance(value, np.generic | np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def load_policy(path, *, env: str | None = None, obs_layout: str | None = None) -> Policy:
    """Load a policy file; with ``env``/``obs_layout`` given, refuse a file trained for others."""
    path = Path(path)
    if not path.is_file():
        raise PolicyFileError(f"no policy file at {path}")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except Exception as exc:  # a truncated or foreign file
        raise PolicyFileError(f"{path} is not a readable .npz policy file: {exc}") from exc
    if "meta" not in arrays:
        raise PolicyFileError(f"{path} has no 'meta' entry: not an mjx-reach policy file")
    meta = json.loads(str(arrays["meta"]))
    if meta.get("format") != FORMAT:
        raise PolicyFileError(f"{path} is a {meta.get('format')!r} file, not {FORMAT!r}")
    if meta.get("format_version") != FORMAT_VERSION:
        raise PolicyFileError(
            f"{path} has format version {meta.get('format_version')}, this reader reads "
            f"version {FORMAT_VERSION}: re-export the policy with this version of mjx-reach"
        )
    if env is not None and meta["env"].get("name") != env:
        raise PolicyFileError(
            f"{path} was trained on {meta['env'].get('name')!r}, not {env!r}: pick a policy "
            f"for {env} or run the env it was made for"
        )
    if obs_layout is not None and meta["obs_layout"] != obs_layout:
        raise PolicyFileError(
            f"{path} expects the {meta['obs_layout']!r} observation layout, not {obs_layout!r}"
        )
    n_hidden = sum(1 for k in arrays if k.startswith("hidden_") and k.endswith("/kernel"))
    names = [f"hidden_{i}" for i in range(n_hidden)] + ["output"]
    layers = tuple((arrays[f"{n}/kernel"], arrays[f"{n}/bias"]) for n in names)
    return Policy(layers, arrays["obs_mean"], arrays["obs_var"], meta)
