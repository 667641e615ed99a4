"""Stable-Baselines3 baselines (the study's other algorithms) on the Gymnasium reacher.

``mjx-reach train --algo sb3_a2c`` (or any ``sb3`` entry of ``train.algos``) lands here through
``train.runner``, which owns the run directory and summary. A run keeps the JAX runner's
layout — ``config.yaml``, ``versions.json``, ``summary.json`` and per seed ``curve.csv``,
``tb/`` and ``policy.npz`` — and its metrics: curves carry the episode statistics
of each chunk of ``log_every`` env steps, the summary the study's metrics of ``eval_episodes``
deterministic episodes per seed of the exported policy file (``mjx-reach eval``'s numbers for
it). Seeds train as parallel
processes, up to the core count.

Each algorithm's config is a dataclass made from its SB3 constructor's scalar keywords (so the
YAML keys are SB3's own names) plus the fields of ``SB3Config``. Observations go through
``VecNormalize`` (with ``train.normalization``'s epsilon and clip, which the policy file
records), and every agent exports its deterministic actor to the robot-PC policy file.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from hardware.observation import READ_AS
from hardware.policy import Policy, load_policy
from hardware.validation import (
    ANY,
    Rule,
    Together,
    at_least,
    fraction,
    one_of,
    option,
    positive,
)
from mjx_reach.errors import ConfigError
from mjx_reach.extras import require
from train import algos, her
from train.config import RunConfig
from train.networks import HIDDEN_RULE
from train.normalization import CLIP, EPS
from train.platform import usable_cores

SKIPPED = (
    "policy",
    "env",
    "verbose",
    "seed",
    "device",
    "tensorboard_log",
    "policy_kwargs",
    "_init_setup_model",
    "stats_window_size",
    "optimize_memory_usage",
)
PACKAGES = ("stable-baselines3", "sb3-contrib", "torch", "gymnasium", "mujoco", "pybullet")


@dataclass
class SB3Config:
    """Settings of ours around an SB3 algorithm; subclasses add the algorithm's keywords."""

    # parallel envs of one seed (8 for A2C/PPO/TRPO, as in the study)
    num_envs: int = option(1, at_least(1))
    backend: str = option("mujoco", one_of("mujoco", "pybullet"))  # the Gymnasium backend
    # VecNormalize observations (and rewards, see norm_reward)
    normalize: bool = option(True)
    norm_reward: bool = option(True)
    hidden: tuple[int, ...] = option((64, 64), HIDDEN_RULE)
    # the torch activations build_model maps
    activation: str = option("tanh", one_of("tanh", "relu"))
    log_std_init: float = option(0.0)  # Gaussian policies (A2C, PPO, TRPO) only
    action_noise_std: float = option(0.1, at_least(0))  # Gaussian exploration of DDPG/TD3
    n_sampled_goal: int = option(4, at_least(0))  # HER
    goal_selection_strategy: str = option("future", one_of(*her.STRATEGIES))  # HER
    # env steps per curve row (a "chunk", as the JAX runner's)
    log_every: int = option(10_000, at_least(1))

    OWN = (
        "num_envs",
        "backend",
        "normalize",
        "norm_reward",
        "hidden",
        "activation",
        "log_std_init",
        "action_noise_std",
        "n_sampled_goal",
        "goal_selection_strategy",
        "log_every",
    )
    TOGETHER = (
        Together(
            ("buffer_size", "num_envs"),
            lambda c: (
                f"buffer_size={c.buffer_size} must be at least num_envs={c.num_envs}"
                if isinstance(getattr(c, "buffer_size", None), int) and c.buffer_size < c.num_envs
                else None
            ),
        ),
        Together(
            ("n_steps", "num_envs"),
            lambda c: (
                "n_steps*num_envs must be at least 2 (SB3 PPO/TRPO)"
                if _rollout_minibatched(c) and c.n_steps * c.num_envs < 2
                else None
            ),
        ),
    )

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def algo_kwargs(self) -> dict:
        """The SB3 constructor's keywords held by this config."""
        return {k: v for k, v in self.to_dict().items() if k not in self.OWN}


def _rollout_minibatched(cfg) -> bool:
    """Whether ``cfg`` is SB3 PPO's or TRPO's: rollouts of ``n_steps`` cut into minibatches
    (off-policy SB3 algorithms have ``n_steps`` too: their n-step returns)."""
    return all(hasattr(cfg, k) for k in ("n_steps", "batch_size", "gae_lambda"))


def sb3_class(algo: str):
    """The SB3 class behind ``algo`` (its ``train.algos`` entry)."""
    entry = algos.get(algo)
    if entry.family != algos.SB3:
        raise ConfigError(f"{algo!r} is a JAX trainer, not an SB3 baseline")
    require("sb3", f"the SB3 baseline {algo!r}")
    return entry.load()


def planned_steps(algo: str, cfg: SB3Config, total: int) -> int:
    """The env steps SB3's ``learn(total)`` runs: whole rollouts of ``n_steps`` x ``num_envs``
    (on-policy) or whole steps of all ``num_envs`` envs (off-policy)."""
    block = cfg.n_steps * cfg.num_envs if on_policy(algo) else cfg.num_envs
    return -(-total // block) * block


def on_policy(algo: str) -> bool:
    """Whether ``algo``'s SB3 class collects rollouts (A2C, PPO, TRPO) rather than a buffer."""
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    return issubclass(sb3_class(algo), OnPolicyAlgorithm)


_SB3_COUNTS = (
    "n_steps",
    "n_epochs",
    "batch_size",
    "buffer_size",
    "gradient_steps",
    "train_freq",
    "n_critic_updates",
    "cg_max_steps",
    "line_search_max_iter",
    "target_update_interval",
    "sub_sampling_factor",
    "policy_delay",
)
SB3_KEYWORD_RULES = {
    **{name: at_least(1) for name in _SB3_COUNTS},
    **dict.fromkeys(("learning_rate", "clip_range", "max_grad_norm", "cg_damping"), positive()),
    **dict.fromkeys(
        ("learning_starts", "vf_coef", "target_policy_noise", "target_noise_clip"), at_least(0)
    ),
    "ent_coef": at_least(0),  # or SAC's "auto"
    "rms_prop_eps": positive(),
    "gamma": fraction(low_open=True),
    "gae_lambda": fraction(),
    "tau": fraction(low_open=True),
    "line_search_shrinking_factor": fraction(low_open=True, high_open=True),
    "target_kl": Rule(low=0, low_open=True, optional=True),
    "clip_range_vf": Rule(low=0, low_open=True, optional=True),
}
"""What the SB3 constructors' keywords accept, by SB3's own names (the fields ``config_class``
makes from a signature); a keyword not listed takes any value of its type."""
OPTIONAL_NUMBERS = ("target_kl", "clip_range_vf")
"""Keywords whose SB3 default is ``None`` (off) that a config may set to a number (PPO's
early stop on KL and value clipping, which the study's PPO2 settings use)."""


def config_class(algo: str) -> type[SB3Config]:
    """The config dataclass of ``algo``: ``SB3Config`` plus its SB3 class's scalar keywords."""
    params = inspect.signature(sb3_class(algo).__init__).parameters
    extra = []
    for name, p in params.items():
        if name == "self" or name in SKIPPED or name in SB3Config.OWN:
            continue
        if isinstance(p.default, bool | int | float | str):
            rule = SB3_KEYWORD_RULES.get(name, ANY)
            extra.append((name, type(p.default), option(p.default, rule)))
        elif p.default is None and name in OPTIONAL_NUMBERS:  # None: SB3's "off"
            extra.append((name, float, option(None, SB3_KEYWORD_RULES[name])))
    defaults = (
        {"num_envs": 8, "hidden": (64, 64), "activation": "tanh"}
        if on_policy(algo)
        else {"num_envs": 1, "hidden": (256, 256), "activation": "relu"}
    )
    own = [(k, type(v), dataclasses.field(default=v)) for k, v in defaults.items()]
    return dataclasses.make_dataclass(f"{algo.upper()}Config", own + extra, bases=(SB3Config,))


def make_gym_env(run: RunConfig, backend: str):
    from mjx_reach.gym_env import make_env

    return make_env(run.env, backend=backend, **run.env_kwargs())


def make_vec_env(run: RunConfig, cfg: SB3Config):
    """``cfg.num_envs`` Monitor-wrapped envs in one process, under ``VecNormalize``."""
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    venv = DummyVecEnv([lambda: Monitor(make_gym_env(run, cfg.backend))] * cfg.num_envs)
    if not cfg.normalize:
        return venv
    gamma = getattr(cfg, "gamma", 0.99)
    return VecNormalize(
        venv, norm_obs=True, norm_reward=cfg.norm_reward, clip_obs=CLIP, gamma=gamma, epsilon=EPS
    )


def build_model(algo: str, cfg: SB3Config, venv, seed: int):
    """The SB3 model of ``algo`` with ``cfg``'s keywords, network and (for HER) replay buffer."""
    import torch

    activation = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[cfg.activation]
    hidden = list(cfg.hidden)
    kwargs = cfg.algo_kwargs()
    if on_policy(algo):
        policy_kwargs = {
            "net_arch": {"pi": hidden, "vf": hidden},
            "activation_fn": activation,
            "log_std_init": cfg.log_std_init,
        }
    else:
        policy_kwargs = {"net_arch": hidden, "activation_fn": activation}
    if algo in ("sb3_ddpg", "sb3_td3", "sb3_td3_her") and cfg.action_noise_std > 0:
        from stable_baselines3.common.noise import NormalActionNoise

        n = venv.action_space.shape[0]
        kwargs["action_noise"] = NormalActionNoise(np.zeros(n), np.full(n, cfg.action_noise_std))
    policy = "MlpPolicy"
    if algo.endswith("_her"):
        from stable_baselines3 import HerReplayBuffer

        policy = "MultiInputPolicy"
        kwargs["replay_buffer_class"] = HerReplayBuffer
        kwargs["replay_buffer_kwargs"] = {
            "n_sampled_goal": cfg.n_sampled_goal,
            "goal_selection_strategy": cfg.goal_selection_strategy,
        }
    return sb3_class(algo)(
        policy, venv, policy_kwargs=policy_kwargs, seed=seed, device="cpu", **kwargs
    )


def _callback_class():
    from stable_baselines3.common.callbacks import BaseCallback

    from train.common import EPISODE_KEYS

    class ChunkCallback(BaseCallback):
        """Collects finished episodes; every ``every`` env steps hands a curve row to ``sink``.

        A row has the JAX runner's columns: ``env_steps``, ``wall_time``, ``episodes`` and the
        episode means (raw Monitor return, final distance, final-step success flags; NaN when
        no episode ended in the chunk). ``sink(row)`` returning False stops training.
        """

        def __init__(self, every: int, sink):
            super().__init__()
            self.every, self.sink = every, sink
            self.episodes: list[dict] = []
            self.next_row = every
            self.stopped = False

        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
                if done and "episode" in info:
                    self.episodes.append({"return": info["episode"]["r"], **info})
            if self.num_timesteps >= self.next_row:
                self.next_row += self.every
                return self._emit()
            return True

        def _on_training_end(self) -> None:
            if self.episodes and not self.stopped:
                self._emit()

        def _emit(self) -> bool:
            row = {
                "env_steps": self.num_timesteps,
                "wall_time": round(time.perf_counter() - self.t0, 3),
                "episodes": float(len(self.episodes)),
            }
            for key in EPISODE_KEYS:
                values = [e[key] for e in self.episodes]
                row[key] = float(np.mean(values)) if values else math.nan
            self.episodes = []
            self.stopped = self.sink(row) is False
            return not self.stopped

    return ChunkCallback


def normalize(venv, obs):
    """Observations as the policy saw them in training (``VecNormalize`` statistics)."""
    from stable_baselines3.common.vec_env import VecNormalize

    return venv.normalize_obs(obs) if isinstance(venv, VecNormalize) else obs


def evaluate(model, venv, run: RunConfig, backend: str, episodes: int) -> dict:
    """The study's metrics of the live model's deterministic policy (``model.predict``) on the
    episodes ``mjx-reach eval --backend <backend>`` plays (``eval.evaluate.gym_metrics``): the
    benchmark's evaluations during training; the final one scores the exported file."""
    from eval.evaluate import gym_metrics

    def act(obs):
        return model.predict(normalize(venv, obs), deterministic=True)[0]

    return gym_metrics({"name": run.env, **run.env_kwargs()}, act, backend, episodes)


def evaluate_policy(policy: Policy, backend: str, episodes: int) -> dict:
    """The study's metrics of an exported policy file (its NumPy forward pass, the robot's) on
    ``backend``: what ``mjx-reach eval --backend <backend>`` prints for the file."""
    from eval.evaluate import gym_metrics

    def act(obs):
        return policy.act(obs)

    return gym_metrics(policy.env, act, backend, episodes)


def _stack(obs: list):
    if isinstance(obs[0], dict):
        return {k: np.stack([o[k] for o in obs]) for k in obs[0]}
    return np.stack(obs)


def policy_export(algo: str, model, venv, cfg: SB3Config):
    """The deterministic actor of an SB3 model, with its VecNormalize statistics, as NumPy."""
    from stable_baselines3.common.vec_env import VecNormalize

    from train.common import PolicyExport

    policy = model.policy
    if on_policy(algo):
        modules, squash = [*policy.mlp_extractor.policy_net, policy.action_net], "clip"
    elif algo in ("sb3_sac", "sb3_sac_her"):
        modules, squash = [*policy.actor.latent_pi, policy.actor.mu], "tanh"
    else:
        modules, squash = list(policy.actor.mu), "tanh"
    layers = [
        (m.weight.detach().double().numpy().T, m.bias.detach().double().numpy())
        for m in modules
        if hasattr(m, "weight")
    ]
    size = layers[0][0].shape[0]
    if isinstance(venv, VecNormalize):
        rms = venv.obs_rms
        stats = [rms[k] for k in sorted(rms)] if isinstance(rms, dict) else [rms]
        mean = np.concatenate([s.mean for s in stats])
        var = np.concatenate([s.var for s in stats])
    else:
        mean, var = np.zeros(size), np.ones(size)
    return PolicyExport(layers, mean, var, isinstance(venv, VecNormalize), cfg.activation, squash)


def train_seed(run: RunConfig, algo_cfg: dict, seed: int, sink=None, quiet: bool = True) -> dict:
    """Train, log, evaluate and export one seed; returns its metrics and wall time.

    ``sink(row)`` also sees every curve row (tuning reports them; False stops training);
    unless ``quiet`` each row prints a progress line.
    """
    import torch

    from mjx_reach.registry import env_config
    from train.export import export_policy, record_metrics
    from train.logger import CurveLogger, status_text

    torch.set_num_threads(1)
    cfg = config_class(run.algo)(**algo_cfg)
    seed_dir = Path(run.runs_dir) / run.run / f"seed_{seed}"
    logger = CurveLogger(seed_dir.parent, [seed])
    reward = env_config(run.env, **run.env_kwargs()).reward  # named on every progress line

    def log(row):
        logger.log(seed, row)
        if not quiet:
            done = f"{row['env_steps']:,}/{run.total_steps:,}"
            print(f"{run.algo} seed {seed} {done} {status_text(row, reward=reward)}", flush=True)
        return sink(row) if sink else True

    venv = make_vec_env(run, cfg)
    model = build_model(run.algo, cfg, venv, seed)
    callback = _callback_class()(cfg.log_every, log)
    t0 = time.perf_counter()
    model.learn(run.total_steps, callback=callback)
    wall = time.perf_counter() - t0
    logger.close()
    if callback.stopped:  # pruned by a tuner: nothing to evaluate or keep
        venv.close()
        return {"seed": seed, "metrics": None, "train_wall_s": wall, "stopped": True}
    path = export_policy(
        seed_dir / "policy.npz",
        policy_export(run.algo, model, venv, cfg),
        algorithm=run.algo,
        seed=seed,
        env_name=run.env,
        env_kwargs=run.env_kwargs(),
        metrics={"train_wall_s": wall},
    )
    policy = load_policy(path, env=run.env)
    metrics = evaluate_policy(policy, cfg.backend, run.eval_episodes)
    record_metrics(path, policy, {**metrics, "train_wall_s": wall})
    model.save(seed_dir / "model.zip")
    if cfg.normalize:
        venv.save(str(seed_dir / "vecnormalize.pkl"))
    venv.close()
    steps = int(model.num_timesteps)
    return {
        "seed": seed,
        "metrics": metrics,
        "train_wall_s": wall,
        "stopped": False,
        "steps": steps,
    }


def _worker(args):
    return train_seed(*args)


def train_seeds(run: RunConfig, algo_cfg: SB3Config, quiet: bool = False):
    """Train ``run.seeds`` seeds (parallel processes up to the core count), each evaluated and
    exported; ``(per-seed results, wall time of it all, processes)``. ``train.runner`` owns
    the run directory and writes the summary."""
    from mjx_reach.registry import env_config

    obs = env_config(run.env, **run.env_kwargs()).obs
    if obs in READ_AS:
        raise ConfigError(
            f"obs={obs!r} is read by the JAX trainers' networks ({READ_AS[obs]!r} built from "
            "the dict); SB3's MultiInputPolicy reads the dict's own values: use obs='dict'"
        )
    seeds = [run.seed + i for i in range(run.seeds)]
    jobs = [(run, algo_cfg.to_dict(), s, None, quiet) for s in seeds]
    workers = min(len(seeds), usable_cores())
    t0 = time.perf_counter()
    if workers == 1:
        results = [_worker(job) for job in jobs]
    else:
        with ProcessPoolExecutor(workers, mp_context=get_context("spawn")) as pool:
            results = list(pool.map(_worker, jobs))
    return results, time.perf_counter() - t0, workers
