"""The study's SB3 reference rows: its library family (SB3, SB2's successor) on the study cells.

A row ``sb3_<algo>_<env>`` (``CELLS``) trains Stable-Baselines3 (sb3-contrib for TRPO) with the
study cell's pinned settings (``train/study_cells/<algo>_<env>.yaml``) and its tuned values
(``docs/results/<algo>_<env>/tune.json``), translated field by field into SB3's keywords by one
table per algorithm (``TABLES``). A field SB3 has no keyword for is either held at the value SB3
behaves as (``Fixed``: another value is refused) or listed as a deviation (``Absent``); a pinned
field without a row fails, so nothing is dropped silently. Keywords of ours beyond the fields
(``EXTRA``) are listed too; every one lands in the row's ``config.json``.

``run_cell`` trains the seeds through ``train.runner`` (one run per group of parallel seed
processes, so an interrupted row keeps its finished groups), evaluates every seed's exported
policy on the MJX env with the study family's goals and metric code (``eval.rollout.Evaluator``,
``eval.study.study_reach_times``) in both modes, the random policy beside, and writes the raw
files of a study cell under ``<out>/sb3/<row>/`` (``eval.study_report.load_cells`` reads them).
``mjx-reach study --families sb3`` runs the rows (``SB3``, a ``train.study.Family``).

Steps: 200,000 per seed, rounded up to SB3's whole blocks (``config.json`` states it): A2C
8 envs x 5 = 40 and SAC+HER's one env divide it; PPO (8 x 128) and TRPO (1 x 1024) learn
196 rollouts of 1,024 = 200,704 (+0.35 %). A row whose study cell has no ``tune.json`` yet
(SAC+HER until its study cell is run) fails with the file and the command that makes it.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path

from mjx_reach import rundir
from mjx_reach.errors import ConfigError
from train.config import RunConfig, apply, plain, validate
from train.platform import usable_cores
from train.study import (
    FULL,
    FULL_RESULTS,
    TINY_SIZES,
    Cell,
    Family,
    Scale,
    Study,
    all_cells,
    git_commit,
    launched_by,
    load_settings,
    log_phase,
    machine,
    resolve_cell,
)

FAMILY = "sb3"
"""The folder of these rows under the study's results (``<out>/sb3/<row>/``)."""


@dataclasses.dataclass(frozen=True)
class SB3Cell:
    """One SB3 reference row: the SB3 form of a study cell, with its seed count."""

    study: Cell
    seeds: int

    @property
    def algo(self) -> str:
        return f"sb3_{self.study.algo}"

    @property
    def name(self) -> str:
        return f"sb3_{self.study.name}"

    @property
    def env(self) -> str:
        return self.study.env

    @property
    def primary(self) -> str:
        """The study's rule: on-policy agents stochastic, off-policy deterministic."""
        return "stochastic" if self.study.on_policy else "deterministic"


CELLS = (
    *(SB3Cell(Cell(a, e), 10) for a in ("a2c", "ppo", "trpo") for e in ("env1", "env2")),
    SB3Cell(Cell("sac_her", "env2"), 3),
)
"""The rows: A2C, PPO and TRPO on both envs at 10 seeds; SAC+HER (the slowest) on Env2 at 3."""


def cell_named(name: str) -> SB3Cell:
    for cell in CELLS:
        if cell.name == name:
            return cell
    raise ConfigError(f"unknown SB3 row {name!r}; the rows: {', '.join(c.name for c in CELLS)}")


@dataclasses.dataclass(frozen=True)
class Same:
    """The field's value goes to SB3 keyword (or ``train.sb3.SB3Config`` field) ``keyword``."""

    keyword: str
    note: str = ""


@dataclasses.dataclass(frozen=True)
class Via:
    """SB3 keyword ``keyword`` computed from the cell's values (``how`` says how)."""

    keyword: str
    value: Callable[[dict], object]
    how: str


@dataclasses.dataclass(frozen=True)
class Fixed:
    """No SB3 keyword: SB3 behaves as the field at ``value``; any other value is refused."""

    value: object
    note: str


@dataclasses.dataclass(frozen=True)
class Absent:
    """No SB3 counterpart: the row deviates from the study cell here (listed on the page)."""

    note: str


def _batch(minibatches: str):
    def size(c: dict) -> int:
        rollout = c["rollout_len"] * c["num_envs"]
        if rollout % c[minibatches]:
            raise ConfigError(f"{minibatches}={c[minibatches]} must divide {rollout}")
        return rollout // c[minibatches]

    return size


def _whole(name: str):
    def value(c: dict) -> int:
        if float(c[name]) != int(c[name]):
            raise ConfigError(f"{name}={c[name]} has no SB3 counterpart: SB3 takes whole numbers")
        return int(c[name])

    return value


def _one_rate(c: dict) -> float:
    if not c["actor_lr"] == c["critic_lr"] == c["alpha_lr"]:
        raise ConfigError(
            "SB3 SAC has one learning_rate for actor, critic and temperature: actor_lr, "
            f"critic_lr and alpha_lr must be equal (got {c['actor_lr']}, {c['critic_lr']}, "
            f"{c['alpha_lr']})"
        )
    return c["actor_lr"]


_CHUNK = Absent(
    "a chunk size of the JAX trainer (work per compiled call, one curve row); SB3 has no "
    "chunks: its curve rows come every log_every env steps"
)
_ONPOLICY = {
    "num_envs": Same("num_envs", "parallel envs (DummyVecEnv)"),
    "rollout_len": Same("n_steps", "steps per env per rollout"),
    "updates_per_chunk": _CHUNK,
    "hidden": Same("hidden", "policy_kwargs net_arch pi and vf"),
    "activation": Same("activation", "policy_kwargs activation_fn"),
    "normalize_obs": Same("normalize", "VecNormalize(norm_obs)"),
    "normalize_advantages": Same("normalize_advantage"),
    "lr_schedule": Fixed("constant", "a float learning_rate is a constant schedule in SB3"),
    "learning_rate": Same("learning_rate"),
    "gamma": Same("gamma"),
    "gae_lambda": Same("gae_lambda"),
    "init_log_std": Same("log_std_init", "policy_kwargs log_std_init"),
    "reward_scale": Fixed(1.0, "SB3 learns from the env's reward as it is (norm_reward off)"),
}
TABLES: dict[str, dict[str, Same | Via | Fixed | Absent]] = {
    "a2c": {
        **_ONPOLICY,
        "optimizer": Via(
            "use_rms_prop",
            lambda c: c["optimizer"] == "rmsprop",
            "rmsprop -> True (torch RMSprop, alpha 0.99, eps rms_prop_eps), adam -> False",
        ),
        "vf_coef": Same("vf_coef"),
        "ent_coef": Same("ent_coef"),
        "max_grad_norm": Same("max_grad_norm"),
    },
    "ppo": {
        **_ONPOLICY,
        "minibatches": Via("batch_size", _batch("minibatches"), "n_steps x num_envs / minibatches"),
        "epochs": Same("n_epochs"),
        "clip_value": Via(
            "clip_range_vf",
            lambda c: c["clip_eps"] if c["clip_value"] else None,
            "true -> clip_range_vf = clip_eps (PPO2's cliprange_vf), false -> None",
        ),
        "clip_eps": Same("clip_range"),
        "vf_coef": Same("vf_coef"),
        "ent_coef": Same("ent_coef"),
        "max_grad_norm": Same("max_grad_norm"),
    },
    "trpo": {
        **_ONPOLICY,
        "learning_rate": Same("learning_rate", "the value function's Adam rate in both"),
        "max_kl": Same("target_kl"),
        "cg_iters": Same("cg_max_steps"),
        "cg_damping": Same("cg_damping"),
        "line_search_steps": Same("line_search_max_iter"),
        "line_search_shrink": Same("line_search_shrinking_factor"),
        "vf_epochs": Same("n_critic_updates", "passes of the value function over the rollout"),
        "vf_minibatches": Via(
            "batch_size", _batch("vf_minibatches"), "n_steps x num_envs / vf_minibatches"
        ),
    },
    "sac_her": {
        "num_envs": Same("num_envs"),
        "collect_steps": Same("train_freq", "env steps (of every env) between updates"),
        "grad_steps": Same("gradient_steps"),
        "iterations_per_chunk": _CHUNK,
        "buffer_size": Same("buffer_size"),
        "batch_size": Same("batch_size"),
        "learning_starts": Same("learning_starts", "uniform random actions first, in both"),
        "hidden": Same("hidden", "policy_kwargs net_arch of actor and critics"),
        "activation": Same("activation", "policy_kwargs activation_fn"),
        "normalize_obs": Same("normalize", "VecNormalize(norm_obs) over every key"),
        "n_critics": Fixed(2, "SB3 SAC's twin critics (its policy's n_critics default)"),
        "policy_delay": Fixed(1, "SB3 SAC updates the actor at every gradient step"),
        "her_strategy": Same("goal_selection_strategy", "HerReplayBuffer"),
        "her_k": Via("n_sampled_goal", _whole("her_k"), "HerReplayBuffer, a whole number"),
        "actor_lr": Via("learning_rate", _one_rate, "SB3's one rate; needs critic_lr, alpha_lr ="),
        "critic_lr": Via("learning_rate", _one_rate, "SB3's one rate (= actor_lr)"),
        "alpha_lr": Via("learning_rate", _one_rate, "SB3's one rate (= actor_lr)"),
        "gamma": Same("gamma"),
        "tau": Same("tau"),
        "init_alpha": Via(
            "ent_coef", lambda c: f"auto_{c['init_alpha']:g}", "learnt from init_alpha: auto_<it>"
        ),
        "noise_correlation": Fixed(0.0, "SB3 SAC's uncorrelated Gaussian (use_sde off)"),
        "reward_scale": Fixed(1.0, "SB3 learns from the env's reward as it is (norm_reward off)"),
        "action_l2": Fixed(0.0, "SB3's actor loss has no L2 cost on the pre-tanh mean"),
    },
}
"""Per study algorithm: each pinned (or tuned) field of its cells -> its SB3 form."""

EXTRA: dict[str, dict[str, tuple[object, str]]] = {
    "a2c": {
        "norm_reward": (False, "the study cells normalise observations, not rewards"),
        "rms_prop_eps": (1e-5, "SB2's RMSprop epsilon (the JAX A2C's)"),
    },
    "ppo": {
        "norm_reward": (False, "the study cells normalise observations, not rewards"),
        "target_kl": (None, "no early stop on KL, as PPO2"),
    },
    "trpo": {
        "norm_reward": (False, "the study cells normalise observations, not rewards"),
        "sub_sampling_factor": (1, "the whole rollout in the natural-gradient step, as SB2"),
    },
    "sac_her": {
        "norm_reward": (False, "the study cells normalise observations, not rewards"),
        "target_entropy": ("auto", "-action size, the JAX SAC's target"),
        "target_update_interval": (1, "soft target update after every gradient step"),
    },
}
"""SB3 keywords set beyond the table (SB3's default would differ from the study cell)."""

DEVIATIONS = {
    "a2c": [
        "RMSprop: torch's adds epsilon outside the square root (SB2's TensorFlow RMSprop and "
        "SB3's RMSpropTFLike inside); train.sb3 passes no optimizer class.",
    ],
    "ppo": [
        "Value clipping: SB3 clips the value prediction and takes its loss alone; PPO2 (and the "
        "JAX PPO) take the larger of the clipped and the unclipped loss.",
    ],
    "trpo": [],
    "sac_her": [],
}
"""Differences that remain although every field has an SB3 form."""
COMMON_DEVIATIONS = [
    "Training runs on the Gymnasium env's MuJoCo C backend (kinematic mode, as the study "
    "cell's); the evaluation plays the exported policies on the MJX env, as the study family's.",
    "Seeds train as one process each, as the study did, up to the core count at a time.",
]


@dataclasses.dataclass(frozen=True)
class Translation:
    """What a row's SB3 run is made of, recorded in its ``config.json``."""

    keywords: dict  # SB3 keywords / SB3Config fields set from the cell and EXTRA
    table: list  # one row per field: field, value, SB3 form
    deviations: list  # what remains different from the study cell


def translate(algo: str, values: dict) -> Translation:
    """The SB3 keywords of a study cell's ``values`` (pinned + tuned) by ``TABLES[algo]``."""
    table = TABLES[algo]
    missing = sorted(set(values) - set(table))
    if missing:
        raise ConfigError(
            f"no SB3 translation of {algo} field(s) {', '.join(missing)}: add a row to "
            f"train.study_sb3.TABLES[{algo!r}] (Same, Via, Fixed or Absent)"
        )
    keywords, rows, deviations = {}, [], []
    for name, value in values.items():
        entry = table[name]
        row = {"field": name, "value": value}
        if isinstance(entry, Same):
            keywords[entry.keyword] = value
            row |= {"sb3": entry.keyword, "note": entry.note}
        elif isinstance(entry, Via):
            keywords[entry.keyword] = entry.value(values)
            row |= {"sb3": entry.keyword, "sb3_value": keywords[entry.keyword], "note": entry.how}
        elif isinstance(entry, Fixed):
            if value != entry.value:
                raise ConfigError(
                    f"{algo} {name}={value!r} has no SB3 counterpart: SB3 behaves as "
                    f"{name}={entry.value!r} only ({entry.note})"
                )
            row |= {"sb3": None, "note": f"held: {entry.note}"}
        else:
            row |= {"sb3": None, "note": f"deviation: {entry.note}"}
            deviations.append(f"{name}={value!r}: {entry.note}")
        rows.append(row)
    for key, (value, why) in EXTRA[algo].items():
        keywords[key] = value
        rows.append({"field": None, "value": None, "sb3": key, "sb3_value": value, "note": why})
    return Translation(keywords, rows, deviations + DEVIATIONS[algo] + COMMON_DEVIATIONS)


def tuned_values(cell: SB3Cell, results: Path = FULL_RESULTS) -> tuple[dict, str]:
    """The study cell's tuned values and where they come from; a clear error when absent."""
    path = Path(results) / cell.study.name / "tune.json"
    if not path.is_file():
        raise ConfigError(
            f"{cell.name} needs the tuned values of the study cell {cell.study.name}: {path} "
            f"does not exist; tune that cell first with `mjx-reach study --algos "
            f"{cell.study.algo} --envs {cell.study.env_short}` and the same --out (its "
            "tune.json lands there)"
        )
    prov = json.loads(path.read_text())
    return dict(prov["best_params"]), f"{path} (best trial {prov.get('best_trial')})"


def resolve(
    cell: SB3Cell, tiny: bool = False, tuned: dict | None = None, results: Path = FULL_RESULTS
):
    """``(run, sb3_cfg, translation)`` of a row: the study cell's pinned settings with its tuned
    values (``tuned``, else read from ``results``), ``--tiny`` sizes, in SB3's keywords."""
    from train import sb3

    if tuned is None:
        tuned, _ = tuned_values(cell, results)
    pinned = load_settings(cell.study)
    episode = int(pinned["env_options"]["episode_length"])
    sizes = tiny_sizes(cell, episode) if tiny else {}
    _, jax_cfg = resolve_cell(cell.study, tuned, {}, sizes)  # checks the tuned names and values
    values = {k: getattr(jax_cfg, k) for k in {**pinned["algo_config"], **tuned}}
    values = {k: list(v) if isinstance(v, tuple) else v for k, v in values.items()}
    translation = translate(cell.study.algo, values)
    keywords = translation.keywords
    # --tiny: one episode per env after the warm-up, so every curve has a finished episode
    steps = episode * keywords["num_envs"] + keywords.get("learning_starts", 0)
    steps = steps if tiny else FULL.steps
    keywords = {**keywords, "log_every": steps if tiny else 10_000}
    run = dataclasses.replace(
        RunConfig(algo=cell.algo, env=cell.env, platform="cpu"),
        obs=pinned["obs"],
        env_options=dict(pinned["env_options"]),
    )
    run = apply(run, {"seeds": cell.seeds, "total_steps": steps}, "the SB3 row")
    cfg = apply(sb3.config_class(cell.algo)(), keywords, f"the {cell.name} translation")
    validate(run, {}, "run config")
    validate(cfg, {}, f"{cell.algo} config")
    return run, cfg, translation


def tiny_sizes(cell: SB3Cell, episode: int) -> dict:
    """The study's ``--tiny`` sizes; HER's warm-up a whole episode (SB3's HerReplayBuffer
    samples only once an episode has ended)."""
    her = cell.study.algo.endswith("_her")
    return {**TINY_SIZES, "learning_starts": episode} if her else dict(TINY_SIZES)


def seed_groups(seeds: list[int], size: int) -> list[list[int]]:
    return [seeds[i : i + size] for i in range(0, len(seeds), size)]


def _finished_groups(cell_work: Path) -> dict[int, Path]:
    """``{seed: run dir}`` of the seed groups of a row that finished (their summary exists)."""
    done = {}
    for summary in sorted(cell_work.glob("*/summary.json")):
        for seed in json.loads(summary.read_text())["seeds"]:
            done[int(seed)] = summary.parent
    return done


def _group_files(groups: list[Path]) -> tuple[list[dict], dict[int, Path]]:
    """The groups' summaries and ``{seed: seed dir}`` over them."""
    summaries = [json.loads((g / "summary.json").read_text()) for g in groups]
    pairs = zip(groups, summaries, strict=True)
    return summaries, {int(s): g / f"seed_{s}" for g, x in pairs for s in x["seeds"]}


def train_row(cell: SB3Cell, run: RunConfig, cfg, work: Path, time_left=None) -> bool:
    """Train the row's seeds not trained yet, a group of parallel processes (the core count)
    per ``train.runner`` run; a group cut off is started again. False: out of time."""
    from train.runner import train

    cell_work = Path(work) / cell.name
    seeds = [run.seed + i for i in range(run.seeds)]
    for stale in cell_work.glob("seeds_*"):
        if not (stale / "summary.json").is_file():  # a group cut off before its summary
            with rundir.writer(stale):  # RunBusyError while a live process trains it
                shutil.rmtree(stale)
    done = _finished_groups(cell_work)
    want = json.loads(json.dumps({"steps": run.total_steps, "algo": plain(cfg.to_dict())}))
    for group in sorted(set(done.values()), key=str):
        summary = json.loads((group / "summary.json").read_text())
        if {"steps": summary["steps_requested"], "algo": summary["algo_config"]} != want:
            raise ConfigError(
                f"{group} was trained with other settings or steps than {cell.name} asks now: "
                f"remove it (or give another work directory) to train those seeds again"
            )
    todo = [s for s in seeds if s not in done]
    for group in seed_groups(todo, usable_cores()):
        if time_left is not None and not time_left():
            return False
        flags = {"seed": group[0], "seeds": len(group), "run": f"seeds_{group[0]}-{group[-1]}"}
        flags |= {"runs_dir": str(cell_work)}
        train(dataclasses.replace(run, **flags), cfg, quiet=True)
    return True


def gaussian_fn(meta: dict):
    """``gaussian(params, obs) -> (mean, log_std)`` of an SB3 agent's action distribution before
    any clip or squash, for batched raw observations: the policy file's forward pass (its
    normalisation and hidden layers, ``meta``) with the last layer's output as the mean, and
    the log std of ``params['log_std']``: a vector (A2C/PPO/TRPO) or SAC's layer on the last
    hidden features, clipped to [-20, 2] as SB3's actor does."""
    import jax.numpy as jnp

    from mjx_reach.episodes import jax_features

    features = jax_features(meta)

    def gaussian(p, obs):
        x = features(p, obs)
        kernel, bias = p["layers"][-1]
        if isinstance(p["log_std"], tuple):
            log_std = jnp.clip(x @ p["log_std"][0] + p["log_std"][1], -20.0, 2.0)
        else:
            log_std = jnp.broadcast_to(p["log_std"], (*x.shape[:-1], kernel.shape[1]))
        return x @ kernel + bias, log_std

    return gaussian


def gaussian_params(policy, model: Path) -> dict:
    """``gaussian_fn``'s params of one seed: its policy file's weights and statistics, and the
    log std (vector or SAC's layer) from its ``model.zip``."""
    import jax.numpy as jnp
    from stable_baselines3.common.save_util import load_from_zip_file

    _, params, _ = load_from_zip_file(model, device="cpu", load_data=False)
    state = params["policy"]

    def array(x):
        return jnp.asarray(x, jnp.float32)

    out = {
        "layers": [(array(k), array(b)) for k, b in policy.layers],
        "obs_mean": array(policy.obs_mean),
        "obs_var": array(policy.obs_var),
    }
    if policy.meta["squash"] == "tanh":  # SAC: a state-dependent log std
        weight, bias = state["actor.log_std.weight"], state["actor.log_std.bias"]
        out["log_std"] = (array(weight.numpy().T), array(bias.numpy()))
    else:
        out["log_std"] = array(state["log_std"].numpy())
    return out


def sampling_policy(policies: list, models: list[Path], seeds: list[int]):
    """``(params, act)`` of the stochastic policy of SB3 agents for ``Evaluator(noisy=True)``:
    A2C/PPO/TRPO ``clip(mean + exp(log_std) * noise, -1, 1)`` (SB3's ``predict`` clips to the
    action space), SAC ``tanh(mean + exp(log_std) * noise)``. Each seed draws its noise from
    ``PRNGKey(1000 + seed)``, as the study family's."""
    import jax
    import jax.numpy as jnp

    gaussian = gaussian_fn(policies[0].meta)
    squashed = policies[0].meta["squash"] == "tanh"
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *map(gaussian_params, policies, models))
    own = jnp.stack([jax.random.PRNGKey(1000 + s) for s in seeds])

    def act(params, obs, key):
        p, own = params
        mean, log_std = gaussian(p, obs)
        key = jax.random.fold_in(own, jax.random.bits(key))
        sample = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape)
        return jnp.tanh(sample) if squashed else jnp.clip(sample, -1.0, 1.0)

    return (stacked, own), act


def evaluate_row(cell: SB3Cell, seed_dirs: dict[int, Path], run: RunConfig, episodes: int):
    """Every seed's metrics in both modes and the random policy's on the study family's goals
    (``EVAL_SEED``), env (``study_env``: −d²) and metric code."""
    from eval.evaluate import stacked_policies
    from eval.rollout import Evaluator, random_keys, study_env
    from eval.study import study_reach_times
    from hardware.policy import load_policy

    seeds = sorted(seed_dirs)
    policies = [load_policy(seed_dirs[s] / "policy.npz", env=run.env) for s in seeds]
    env = study_env(run.env, run.env_kwargs())
    params, act = stacked_policies(cell.name, policies)
    models = [seed_dirs[s] / "model.zip" for s in seeds]
    noisy_params, noisy_act = sampling_policy(policies, models, seeds)
    rollouts = {
        "deterministic": Evaluator(env, act, episodes)(params),
        "stochastic": Evaluator(env, noisy_act, episodes, noisy=True)(noisy_params),
        "random": Evaluator(env, None, episodes)(random_keys(seeds)),
    }
    out = {}
    for mode, r in rollouts.items():
        out[mode] = {
            str(seed): {**metrics, **study_reach_times(r.distances[i], r.lengths[i])}
            for i, (metrics, seed) in enumerate(zip(r.metrics(), seeds, strict=True))
        }
    return out


def _curves(seed_dirs: dict[int, Path], dest: Path) -> None:
    """Every seed's ``curve.csv`` in one file with a leading ``seed`` column."""
    rows, header = [], None
    for seed in sorted(seed_dirs):
        with open(seed_dirs[seed] / "curve.csv", newline="") as f:
            reader = csv.reader(f)
            header = next(reader)
            rows += [[str(seed), *r] for r in reader]
    with open(dest, "w", newline="") as f:
        writer = csv.writer(f)
        if header:
            writer.writerow(["seed", *header])
        writer.writerows(rows)


def _rounding(cell: SB3Cell, cfg, asked: int, steps: int) -> str:
    from train import sb3

    block = cfg.n_steps * cfg.num_envs if sb3.on_policy(cell.algo) else cfg.num_envs
    off = 100.0 * (steps - asked) / asked
    return (
        f"{asked:,} asked; SB3 learns whole blocks of {block:,} env steps "
        f"({'n_steps x n_envs' if sb3.on_policy(cell.algo) else 'n_envs'}): "
        f"{steps // block:,} blocks = {steps:,} ({off:+.2f} %)"
    )


def write_row(dest: Path, cell: SB3Cell, run, cfg, translation, evals, groups, info) -> None:
    """The row's ``config.json``, ``eval.json``, ``curves.csv`` and ``best_policy.npz``."""
    from train import sb3

    summaries, seed_dirs = _group_files(groups)
    per_seed = {str(s): w for x in summaries for s, w in x["train_wall_s_per_seed"].items()}
    steps = summaries[0]["total_steps_per_seed"]
    cls = sb3.sb3_class(cell.algo)
    config = {
        "cell": cell.name,
        "family": FAMILY,
        "study_cell": cell.study.name,
        "settings_file": f"train/study_cells/{cell.study.settings_path.name}",
        "settings": load_settings(cell.study),
        "tuned": info["tuned"],
        "tuned_source": info["tuned_source"],
        "tiny_sizes": tiny_sizes(cell, run.env_kwargs()["episode_length"]) if info["tiny"] else {},
        "resolved": {"run": plain(run.to_dict()), "algo": plain(cfg.to_dict())},
        "sb3": {
            "class": f"{cls.__module__.split('.')[0]}.{cls.__name__}",
            "keywords": plain(cfg.algo_kwargs()),
            "translation": translation.table,
            "deviations": translation.deviations,
            "steps": _rounding(cell, cfg, run.total_steps, steps),
            "seed_groups": [x["seeds"] for x in summaries],
            # the same files' deterministic episodes on the training backend (MuJoCo C), same goals
            "train_backend_deterministic": {s: m for x in summaries for s, m in x["eval"].items()},
        },
        "scale": info["scale"],
        "commit": info["commit"],
        "command": info["command"],
        **launched_by(),
        "versions": json.loads((groups[0] / "versions.json").read_text()),
        "machine": machine(),
    }
    (dest / "config.json").write_text(json.dumps(config, indent=2, default=str) + "\n")
    record = {
        "cell": cell.name,
        "algo": cell.algo,
        "env": cell.env,
        "obs": run.obs,
        "episodes": info["episodes"],
        "steps_per_seed": steps,
        "steps_asked": run.total_steps,
        "primary_mode": cell.primary,
        # the sum of the seeds' learn() times: train_wall_s / seeds is the mean per seed
        "train_wall_s": sum(per_seed.values()),
        "train_wall_s_per_seed": per_seed,
        "compile_s": 0.0,
        "seeds": sorted(int(s) for s in evals["deterministic"]),
        "diverged": {},  # the study cells' key: SB3 seeds train apart, none is ever frozen
        **evals,
    }
    (dest / "eval.json").write_text(json.dumps(record, indent=2, default=float) + "\n")
    _curves(seed_dirs, dest / "curves.csv")
    best = max(evals[cell.primary], key=lambda s: evals[cell.primary][s]["return"])
    shutil.copyfile(seed_dirs[int(best)] / "policy.npz", dest / "best_policy.npz")


def train_device(processes: int) -> str:
    """What the SB3 seeds ran on: torch on the CPU, one process (one thread) per seed."""
    cores = usable_cores()
    return (
        f"cpu, torch ({processes} seed process(es) at a time on {cores} core(s) of "
        f"{os.cpu_count()})"
    )


def run_cell(
    out_root: Path,
    work: Path,
    cell: SB3Cell,
    scale: Scale = FULL,
    tiny: bool = False,
    command: str = "",
    commit: str | None = None,
    results: Path = FULL_RESULTS,
    time_left: Callable[[], bool] | None = None,
) -> bool:
    """The SB3 row ``cell`` under ``out_root/sb3/<row>/`` unless done: train its seeds
    (``min(scale.seeds, cell.seeds)``; steps 200,000, or one episode per env with ``tiny``),
    evaluate ``scale.episodes`` per seed, write the raw files. False: ``time_left`` said stop
    (rerun to resume). Tuned values are read from ``results`` (the study's committed cells)."""
    dest = Path(out_root) / FAMILY / cell.name
    if (dest / "eval.json").is_file():
        print(f"{cell.name}: done ({dest / 'eval.json'})", flush=True)
        return True
    tuned, source = tuned_values(cell, results)
    run, cfg, translation = resolve(cell, tiny, tuned)
    run = dataclasses.replace(run, seeds=min(scale.seeds, cell.seeds), eval_episodes=scale.episodes)
    if not tiny and scale.steps != FULL.steps:
        run = dataclasses.replace(run, total_steps=scale.steps)
    cell_work = Path(work) / cell.name
    if not train_row(cell, run, cfg, work, time_left):
        return False
    done = _finished_groups(cell_work)
    groups = sorted({done[s] for s in range(run.seed, run.seed + run.seeds)}, key=str)
    summaries, seed_dirs = _group_files(groups)
    dest.mkdir(parents=True, exist_ok=True)
    processes = max(x["parallel_processes"] for x in summaries)
    seconds = sum(x["run_wall_s"] for x in summaries)  # the groups' wall, resumed ones too
    log_phase(dest, cell, "train", seconds, device=train_device(processes))
    t0 = time.perf_counter()
    evals = evaluate_row(cell, seed_dirs, run, scale.episodes)
    info = {
        "tuned": tuned,
        "tuned_source": source,
        "tiny": tiny,
        "scale": dataclasses.asdict(scale),
        "episodes": scale.episodes,
        "commit": commit or git_commit(),
        "command": command,
    }
    write_row(dest, cell, run, cfg, translation, evals, groups, info)
    log_phase(dest, cell, "eval", time.perf_counter() - t0)
    return True


@dataclasses.dataclass(frozen=True)
class SB3Family(Family):
    """``mjx-reach study --families sb3``: the rows of ``CELLS`` through the study's loop (skip,
    ``--commit``, page). ``--algos``/``--envs`` pick rows by their study cell; ``--seeds`` caps
    each row's own count; ``--steps`` (but ``--tiny`` trains one episode per env) and ``--episodes``
    as for the other families. Tuned values come from the study cells beside the rows
    (``<out>/<algo>_<env>/tune.json``)."""

    def cells(self, algo_names=None, env_names=None) -> list[SB3Cell]:
        picked = {c.name for c in all_cells(algo_names, env_names)}
        return [c for c in CELLS if c.study.name in picked]

    def selector(self, cell: SB3Cell) -> tuple[str, str]:
        return cell.study.algo, cell.study.env_short

    def run(self, study: Study, cell: SB3Cell) -> bool:
        results = study.out.parent  # the study's results: its cells' tune.json
        return run_cell(
            results,
            study.work,
            cell,
            study.scale,
            study.tiny,
            study.command,
            study.code,
            results,
            study.time_left,
        )


SB3 = SB3Family(FAMILY, FAMILY, tunes=False, full=FULL)
"""The ``sb3`` family of ``train.study.FAMILIES``."""
