"""Evaluate exported policy files (JAX or SB3 agents alike) on MJX, MuJoCo C or PyBullet.

Only the policy file is needed: the env is rebuilt from its ``meta['env']`` settings. Every
backend plays the same deterministic episodes — their goals are those the MJX env draws from
``eval_seed`` — so a policy's rows on two backends differ only by the simulator.

* ``mjx``: every seed of a run and every episode in one compiled call (``vmap`` over the seeds'
  stacked weights); the NumPy weights go through ``mjx_reach.episodes.jax_policy``, a jnp forward
  pass that mirrors ``hardware.policy.Policy.act``.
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
from eval.rollout import (
    EVAL_SEED,
    EvalError,
    episode_goals,
    gym_episodes,
    random_keys,
    scoring_options,
    stacked_rollouts,
)
from hardware.policy import Policy, PolicyFileError, load_policy
from mjx_reach.episodes import jax_policy
from mjx_reach.extras import missing
from mjx_reach.invocation import LATEST, command
from mjx_reach.registry import env_config
from mjx_reach.task import ReachConfig

BACKENDS = ("mjx", "mujoco", "pybullet")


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
    """Per-seed metrics (docs/reference.md#metrics) of a run's policies and of the random
    reference policy."""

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
    if not run_dir.is_dir() and run_dir.name == LATEST:
        raise EvalError(
            f"no {run_dir} yet: it points to the newest run once one is trained "
            f"(`{command('train', '--runs-dir', run_dir.parent)}`), or name a run"
        )
    if not run_dir.is_dir():
        train = command("train", "--run", run_dir.name, "--runs-dir", run_dir.parent)
        raise EvalError(
            f"no run directory {run_dir}: check the run name (see {run_dir.parent}/) or pass "
            f"--runs-dir; train it with `{train}`"
        )
    files = sorted(run_dir.glob("seed_*/policy.npz"), key=_seed_of)
    expected, run_env = _configured(run_dir)
    if not files:
        raise EvalError(
            f"{run_dir} has no policy files (seed_<k>/policy.npz): its training did not "
            f"finish; resume it with "
            f"`{command('train', '--resume', '--run', run_dir.name, '--runs-dir', run_dir.parent)}`"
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


ENV_DEFAULTS = json.loads(json.dumps(ReachConfig().to_dict()))
"""Every env option at its default, as a policy file stores it (lists for tuples)."""


def _signature(policy: Policy) -> tuple:
    """What must agree for seeds to share one compiled forward pass. An env option a file
    predates counts at its default: the env it trained on behaved so."""
    meta = policy.meta
    shapes = tuple(k.shape for k, _ in policy.layers)
    env = {k: v for k, v in {**ENV_DEFAULTS, **meta["env"]}.items() if k != "name"}
    norm = json.dumps(meta["obs_norm"])
    return meta["activation"], meta["squash"], norm, shapes, json.dumps(env, sort_keys=True)


def stacked_policies(name: str, policies: list[Policy]):
    """``(params, act)`` of policy files that share one compiled forward pass: ``params``
    stacks their weights on a leading axis (``stacked_rollouts``); ``name`` is for the error."""
    first = _signature(policies[0])
    for policy in policies[1:]:
        if _signature(policy) != first:
            raise EvalError(
                f"the policy files of {name} differ in architecture or env settings "
                f"(seed {policy.meta['seed']} vs seed {policies[0].meta['seed']}): a run's seeds "
                f"must come from one training config; evaluate the odd file alone with --policy"
            )
    pairs = [jax_policy(p) for p in policies]
    params = jax.tree.map(lambda *xs: jnp.stack(xs), *[p for p, _ in pairs])
    return params, pairs[0][1]


def _mjx(run: Run, episodes: int, eval_seed: int, random: bool):
    name, options = scoring_options(run.env)
    env = mjx_reach.make(name, **options)
    params, act = stacked_policies(run.name, run.policies)
    rollouts = stacked_rollouts(env, act, params, episodes, eval_seed)
    out = [rollouts.metrics()]
    if random:
        out.append(
            stacked_rollouts(env, None, random_keys(run.seeds), episodes, eval_seed).metrics()
        )
    return out, rollouts.timing


def gym_env(meta_env: dict, backend: str):
    """The Gymnasium env a policy was trained for on ``backend`` (``mujoco`` | ``pybullet``),
    with the study's reward."""
    name, options = scoring_options(meta_env)
    import gymnasium

    if backend == "pybullet" and missing("pybullet"):
        raise EvalError(
            "the pybullet backend needs the [pybullet] extra: pip install -e '.[pybullet]' "
            "from the project root (make setup installs every extra), or evaluate with "
            "--backend mjx or mujoco"
        )
    env_id = f"mjx_reach/{name}"
    if env_id not in gymnasium.registry:
        raise EvalError(f"Gymnasium id {env_id} is not registered: mjx_reach.gym_env is missing")
    length = env_config(name, **options).episode_length
    return gymnasium.make(env_id, backend=backend, max_episode_steps=length, **options)


def gym_goals(meta_env: dict, episodes: int, eval_seed: int = EVAL_SEED) -> np.ndarray:
    """The goals the MJX evaluation of a policy's env plays, for the Gymnasium backends."""
    name, options = scoring_options(meta_env)
    return episode_goals(mjx_reach.make(name, **options), episodes, eval_seed)


def gym_metrics(meta_env: dict, act, backend: str, episodes: int, eval_seed: int = EVAL_SEED):
    """Metrics of ``act(obs) -> action`` on a Gymnasium backend over the episodes ``eval``
    plays for ``meta_env`` (a policy file's env settings, or ``{"name": env, **options}``):
    SB3 training's summary uses it, so it and ``mjx-reach eval --backend <it>`` agree."""
    return _gym_play(meta_env, [act], backend, episodes, eval_seed)[0]


def _gym_play(meta_env: dict, acts: list, backend: str, episodes: int, eval_seed: int):
    """Each ``act``'s metrics over the same episodes on one Gymnasium env."""
    goals = gym_goals(meta_env, episodes, eval_seed)
    env = gym_env(meta_env, backend)
    try:
        return [gym_episodes(env, act, goals, eval_seed).metrics() for act in acts]
    finally:
        env.close()


def _gym(run: Run, backend: str, episodes: int, eval_seed: int, random: bool):
    """Every seed's (and the random policy's) metrics on ``backend``."""
    t0 = time.perf_counter()
    acts = [lambda o, p=p: p.act(o) for p in run.policies]
    if random:
        rngs = [np.random.default_rng(s) for s in run.seeds]
        acts += [lambda o, r=r: r.uniform(-1.0, 1.0, 6) for r in rngs]
    metrics = _gym_play(run.env, acts, backend, episodes, eval_seed)
    n = len(run.policies)
    return [metrics[:n]] + ([metrics[n:]] if random else []), {"run_s": time.perf_counter() - t0}


def evaluate_run(
    run: Run,
    backend: str = "mjx",
    episodes: int = 100,
    eval_seed: int = EVAL_SEED,
    random: bool = True,
) -> EvalResult:
    """The study's metrics of every policy of ``run`` (and of the random policy, one stream per
    seed) over ``episodes`` deterministic episodes on ``backend``."""
    if backend not in BACKENDS:
        raise EvalError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if episodes < 1:
        raise EvalError(f"episodes must be a positive number, not {episodes}")
    if backend == "mjx":
        metrics, timing = _mjx(run, episodes, eval_seed, random)
    else:
        metrics, timing = _gym(run, backend, episodes, eval_seed, random)
    per_seed = [dict(zip(run.seeds, group, strict=True)) for group in metrics]
    return EvalResult(run, backend, episodes, per_seed[0], per_seed[1] if random else {}, timing)
