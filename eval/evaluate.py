"""Evaluate exported policy files (JAX or SB3 agents alike) on MJX, MuJoCo C or PyBullet.

Only the policy file is needed: the env is rebuilt from its ``meta['env']`` settings. Every
backend plays the same deterministic episodes — their goals are those the MJX env draws from
``eval_seed`` — so a policy's rows on two backends differ only by the simulator.

* ``mjx``: every seed of a run and every episode in one compiled call (``vmap`` over the seeds'
  stacked weights); the NumPy weights go through ``jax_policy``, a jnp forward pass that mirrors
  ``hardware.policy.Policy.act``.
* ``mujoco`` / ``pybullet``: the Gymnasium envs (``mjx_reach/<env>``), episode by episode,
  with the NumPy ``Policy.act``.

The random policy (uniform actions in [-1, 1]) is the reference row, one action stream per seed.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import yaml

import mjx_reach
from eval.rollout import episode_goals, rollout_fn
from hardware.metrics import episode_metrics, over_seeds
from hardware.observation import flatten
from hardware.policy import Policy, PolicyFileError, load_policy
from mjx_reach.registry import ENVS, env_config
from mjx_reach.task import STUDY_REWARD, ReachConfig

BACKENDS = ("mjx", "mujoco", "pybullet")

JNP_ACTIVATIONS = {
    "tanh": jnp.tanh,
    "relu": jax.nn.relu,
    "elu": jax.nn.elu,
    "silu": jax.nn.silu,
    "swish": jax.nn.silu,
    "identity": lambda x: x,
}
JNP_SQUASHES = {"tanh": jnp.tanh, "clip": lambda x: jnp.clip(x, -1.0, 1.0)}


class EvalError(ValueError):
    """Input that cannot be evaluated; the message names the problem and the fix."""


@dataclass
class Run:
    """The policy files of one run directory (or a single file), sorted by seed."""

    name: str
    path: Path
    policies: list[Policy]
    missing: list[int] = field(default_factory=list)  # configured seeds without a policy file
    summary: dict = field(default_factory=dict)

    @property
    def seeds(self) -> list[int]:
        return [int(p.meta["seed"]) for p in self.policies]

    @property
    def env(self) -> dict:
        return self.policies[0].env

    @property
    def algorithm(self) -> str:
        return str(self.policies[0].meta["algorithm"])

    @property
    def label(self) -> str:
        """Table label: the algorithm, with the observation layout unless it is the study's."""
        obs = self.env.get("obs", "paper")
        return self.algorithm if obs in ("paper", "dict") else f"{self.algorithm} [{obs}]"


@dataclass
class EvalResult:
    """Per-seed SPEC §4 metrics of a run's policies and of the random reference policy."""

    run: Run
    backend: str
    episodes: int
    per_seed: dict[int, dict]
    random: dict[int, dict]
    timing: dict = field(default_factory=dict)


def _seed_of(path: Path) -> int:
    try:
        return int(path.parent.name.removeprefix("seed_"))
    except ValueError:
        return -1


def _configured(run_dir: Path) -> tuple[list[int], str | None]:
    """Seeds and env a run was started with (``summary.json``, else ``config.yaml``)."""
    summary, config = run_dir / "summary.json", run_dir / "config.yaml"
    if summary.is_file():
        data = json.loads(summary.read_text())
        return [int(s) for s in data.get("seeds", [])], data.get("env")
    if config.is_file():
        run = (yaml.safe_load(config.read_text()) or {}).get("run", {})
        first = int(run.get("seed", 0))
        return list(range(first, first + int(run.get("seeds", 0)))), run.get("env")
    return [], None


def load_run(run_dir, env: str | None = None) -> Run:
    """A run's policy files; missing seeds are listed, not fatal, while one file exists."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise EvalError(
            f"no run directory {run_dir}: check the run name (see {run_dir.parent}/) or pass "
            f"--runs-dir; train it with `mjx-reach train --run {run_dir.name}`"
        )
    files = sorted(run_dir.glob("seed_*/policy.npz"), key=_seed_of)
    expected, run_env = _configured(run_dir)
    if not files:
        raise EvalError(
            f"{run_dir} has no policy files (seed_<k>/policy.npz): its training did not "
            f"finish; resume it with `mjx-reach train --resume --run {run_dir.name}`"
        )
    policies = [load_policy(f, env=env) for f in files]
    run_env = run_env or policies[0].env.get("name")
    for path, policy in zip(files, policies, strict=True):
        if policy.env.get("name") != run_env:
            raise PolicyFileError(
                f"{path} was trained on {policy.env.get('name')!r} but {run_dir.name} is a "
                f"{run_env!r} run: move the file to a run of its own env or evaluate it alone "
                f"with --policy"
            )
    found = {int(p.meta["seed"]) for p in policies}
    summary = run_dir / "summary.json"
    data = json.loads(summary.read_text()) if summary.is_file() else {}
    return Run(run_dir.name, run_dir, policies, sorted(set(expected) - found), data)


def policy_run(path, env: str | None = None) -> Run:
    """One policy file evaluated on its own (a one-seed run)."""
    path = Path(path)
    return Run(path.stem, path.parent, [load_policy(path, env=env)])


def env_spec(meta_env: dict) -> tuple[str, dict]:
    """Env name and ``ReachConfig`` options for scoring a policy file's ``meta['env']``.

    The reward is the study's (−d², ``STUDY_REWARD``) whatever the policy trained with, so
    every return in a table compares with the paper's and with every other row.
    """
    name = meta_env.get("name")
    if name not in ENVS:
        raise EvalError(
            f"the policy was trained on env {name!r}, which this version does not register "
            f"(known: {', '.join(ENVS)}): evaluate it with the mjx-reach version that made it"
        )
    keys = ReachConfig.option_names()
    options = {k: tuple(v) if isinstance(v, list) else v for k, v in meta_env.items() if k in keys}
    env_config(name, **options)  # validates the values
    return name, {**options, "reward": STUDY_REWARD}


def jax_policy(policy: Policy):
    """``(params, act)``: the policy's weights as jnp arrays and a jnp forward pass that
    computes exactly ``Policy.act`` (normalise, hidden layers, squash) on batched raw obs."""
    meta = policy.meta
    hidden = JNP_ACTIVATIONS[meta["activation"]]
    squash = JNP_SQUASHES[meta["squash"]]
    norm = meta["obs_norm"]
    params = {
        "layers": [(jnp.asarray(k, jnp.float32), jnp.asarray(b, jnp.float32))
                   for k, b in policy.layers],
        "obs_mean": jnp.asarray(policy.obs_mean, jnp.float32),
        "obs_var": jnp.asarray(policy.obs_var, jnp.float32),
    }  # fmt: skip

    def act(params, obs):
        x = jnp.concatenate([obs[k] for k in sorted(obs)], -1) if isinstance(obs, dict) else obs
        if norm["enabled"]:
            x = (x - params["obs_mean"]) / jnp.sqrt(params["obs_var"] + norm["eps"])
            x = jnp.clip(x, -norm["clip"], norm["clip"])
        for kernel, bias in params["layers"][:-1]:
            x = hidden(x @ kernel + bias)
        kernel, bias = params["layers"][-1]
        return squash(x @ kernel + bias)

    return params, act


def _signature(policy: Policy) -> tuple:
    """What must agree for seeds to share one compiled forward pass."""
    meta = policy.meta
    shapes = tuple(k.shape for k, _ in policy.layers)
    env = {k: v for k, v in meta["env"].items() if k != "name"}
    return meta["activation"], meta["squash"], json.dumps(meta["obs_norm"]), shapes, str(env)


def _stack(run: Run):
    first = _signature(run.policies[0])
    for policy in run.policies[1:]:
        if _signature(policy) != first:
            raise EvalError(
                f"the policy files of {run.name} differ in architecture or env settings "
                f"(seed {policy.meta['seed']} vs seed {run.seeds[0]}): a run's seeds must come "
                f"from one training config; evaluate the odd file alone with --policy"
            )
    pairs = [jax_policy(p) for p in run.policies]
    params = jax.tree.map(lambda *xs: jnp.stack(xs), *[p for p, _ in pairs])
    return params, pairs[0][1]


def _timed(fn, *args):
    """Compile, then run once; outputs as NumPy and the two durations."""
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    t1 = time.perf_counter()
    out = jax.block_until_ready(compiled(*args))
    t2 = time.perf_counter()
    return [np.asarray(x) for x in out], {"compile_s": t1 - t0, "run_s": t2 - t1}


def _mjx(run: Run, episodes: int, eval_seed: int, random: bool):
    name, options = env_spec(run.env)
    env = mjx_reach.make(name, **options)
    key = jax.random.PRNGKey(eval_seed)
    params, act = _stack(run)
    batched = jax.vmap(rollout_fn(env, act, episodes), in_axes=(0, None))
    traces, timing = _timed(batched, params, key)
    out = [_unstack(traces)]
    if random:
        keys = jnp.stack([jax.random.PRNGKey(s) for s in run.seeds])
        rand = jax.vmap(rollout_fn(env, None, episodes), in_axes=(0, None))
        out.append(_unstack(_timed(rand, keys, key)[0]))
    return out, timing


def _unstack(traces) -> list[tuple]:
    dist, lengths, returns = traces
    return [(dist[i], lengths[i], returns[i]) for i in range(len(dist))]


def gym_env(meta_env: dict, backend: str):
    """The Gymnasium env a policy was trained for on ``backend`` (``mujoco`` | ``pybullet``)."""
    name, options = env_spec(meta_env)
    try:
        import gymnasium

        if backend == "pybullet":
            import pybullet  # noqa: F401
    except ImportError as exc:
        raise EvalError(
            f"the {backend} backend needs Gymnasium and PyBullet ({exc}); install them on a CPU "
            f"machine (`pip install -e .`) or evaluate with --backend mjx"
        ) from None
    env_id = f"mjx_reach/{name}"
    if env_id not in gymnasium.registry:
        raise EvalError(f"Gymnasium id {env_id} is not registered: mjx_reach.gym_env is missing")
    length = env_config(name, **options).episode_length
    return gymnasium.make(env_id, backend=backend, max_episode_steps=length, **options)


def gym_traces(env, act, goals: np.ndarray, eval_seed: int):
    """Play one episode per goal with ``act(obs) -> action``; traces padded as on MJX."""
    steps = env.unwrapped.config.episode_length
    dist = np.zeros((len(goals), steps))
    lengths = np.zeros(len(goals), dtype=int)
    returns = np.zeros(len(goals))
    for i, goal in enumerate(goals):
        obs, _ = env.reset(seed=eval_seed + i, options={"goal": goal})
        for t in range(steps):
            obs, reward, terminated, truncated, info = env.step(act(obs))
            dist[i, t:] = info["distance"]
            returns[i] += reward
            lengths[i] = t + 1
            if terminated or truncated:
                break
    return dist, lengths, returns


def _gym(run: Run, backend: str, episodes: int, eval_seed: int, random: bool):
    name, options = env_spec(run.env)
    goals = episode_goals(mjx_reach.make(name, **options), jax.random.PRNGKey(eval_seed), episodes)
    env = gym_env(run.env, backend)
    t0 = time.perf_counter()
    try:
        out = [[gym_traces(env, lambda o, p=p: p.act(flatten(o)), goals, eval_seed)
                for p in run.policies]]  # fmt: skip
        if random:
            rngs = [np.random.default_rng(s) for s in run.seeds]
            out.append([gym_traces(env, lambda o, r=r: r.uniform(-1.0, 1.0, 6), goals, eval_seed)
                        for r in rngs])  # fmt: skip
    finally:
        env.close()
    return out, {"run_s": time.perf_counter() - t0}


def evaluate_run(run: Run, backend: str = "mjx", episodes: int = 100, eval_seed: int = 0,
                 random: bool = True) -> EvalResult:  # fmt: skip
    """SPEC §4 metrics of every policy of ``run`` (and of the random policy, one stream per
    seed) over ``episodes`` deterministic episodes on ``backend``."""
    if backend not in BACKENDS:
        raise EvalError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if episodes < 1:
        raise EvalError(f"episodes must be a positive number, not {episodes}")
    if backend == "mjx":
        traces, timing = _mjx(run, episodes, eval_seed, random)
    else:
        traces, timing = _gym(run, backend, episodes, eval_seed, random)
    metrics = [{s: episode_metrics(*t) for s, t in zip(run.seeds, group, strict=True)}
               for group in traces]  # fmt: skip
    return EvalResult(run, backend, episodes, metrics[0], metrics[1] if random else {}, timing)


def aggregate(per_seed: dict[int, dict]) -> tuple[dict, dict]:
    """Mean and standard deviation over seeds of each metric (NaN-aware: reach times)."""
    return over_seeds(per_seed)
