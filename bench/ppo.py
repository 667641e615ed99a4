"""PPO benchmark: throughput, seed scaling, time to success, and Brax's PPO in the same run.

Sections (each timed with compile separate from steady state):

* ``throughput`` — our PPO env-steps/s on Env1 vs ``brax.training.agents.ppo`` with matched
  env count, rollout, minibatches, epochs and network;
* ``seeds`` — wall time of the same training for 1, 10 and 100 seeds in one program;
* ``success`` — wall time (compile included) until the deterministic SR@5 mm ≥ 0.95 on Env1
  (paper obs) and Env2 (goal obs), evaluating 100 episodes after every chunk;
* ``sweep`` — a batch of hyperparameter settings trained together (vmapped dynamic fields),
  reporting which reach the target first.

Brax 0.14.2 calls ``jax.device_put_replicated``, removed from recent JAX; ``_patch_brax``
restores that one function for this script only.

    source bench/device_setup.sh && python bench/ppo.py --out $OUT/ppo.json
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import time

import jax
import jax.numpy as jnp

from train import loop
from train.common import make_env
from train.config import RunConfig, resolve
from train.ppo import PPO, PPOConfig

GPU = dict(
    num_envs=4096,
    rollout_len=16,
    minibatches=8,
    epochs=4,
    updates_per_chunk=5,
    hidden=(64, 64),
    init_log_std=-1.0,
    learning_rate=1e-3,
)
CPU = {k: v for k, v in GPU.items() if k != "learning_rate"} | dict(
    num_envs=128, rollout_len=32, minibatches=4
)  # the GPU settings at the CPU run's scale, PPOConfig's learning rate
TINY = dict(
    num_envs=32, rollout_len=8, minibatches=2, epochs=2, updates_per_chunk=2, hidden=(16, 16)
)


def _patch_brax() -> None:
    if not hasattr(jax, "device_put_replicated"):

        def device_put_replicated(x, devices):
            return jax.tree.map(
                lambda a: jax.device_put(jnp.stack([a] * len(devices)), devices[0]), x
            )

        jax.device_put_replicated = device_put_replicated


def peak_memory() -> float | None:
    stats = jax.devices()[0].memory_stats() or {}
    peak = stats.get("peak_bytes_in_use")
    return peak / 2**20 if peak else None


def batched(hyper, seeds: int):
    """Dynamic hyperparameters and PRNG keys of ``seeds`` rows (scalars broadcast)."""
    hyper = jax.tree.map(lambda x: jnp.broadcast_to(x, (seeds,)) if jnp.ndim(x) == 0 else x, hyper)
    return hyper, jnp.stack([jax.random.PRNGKey(s) for s in range(seeds)])


def throughput(env_name, obs, settings, seeds=1, chunks=4) -> dict:
    """Env-steps/s of our PPO after compile, for ``seeds`` seeds in one program (the chunk
    after compilation is a warm-up, untimed)."""
    env = make_env(env_name, {"obs": obs})
    cfg = PPOConfig(**settings).with_budget(10**9)
    trainer = PPO(env, cfg)
    hyper, keys = batched(cfg.hyper(), seeds)
    t0 = time.perf_counter()
    times = []
    result = loop.train(trainer, hyper, keys, chunks + 1, progress_fn=lambda u: times.append(u))
    wall = sum(u.seconds for u in times[1:])
    steps = chunks * trainer.steps_per_chunk * seeds
    return {
        "seeds": seeds,
        "compile_s": times[0].seconds + result.compile_s,  # compile and the first chunk
        "steady_s": wall,
        "env_steps_per_s": steps / wall,
        "peak_mib": peak_memory(),
        "total_s": time.perf_counter() - t0,
    }


def brax_throughput(env_name, obs, settings, chunks=4) -> dict:
    """Brax's PPO on the same env through ``mjx_reach.wrappers.brax_env``, matched settings."""
    _patch_brax()
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as brax_ppo

    import mjx_reach
    from mjx_reach.wrappers import brax_env

    s = {**PPOConfig().to_dict(), **settings}
    env = brax_env(mjx_reach.make(env_name, obs=obs))
    per_update = s["num_envs"] * s["rollout_len"]
    epoch_updates = s["updates_per_chunk"]
    total = per_update * epoch_updates * (chunks + 1)
    times = []

    def progress(step, metrics):
        times.append((step, time.perf_counter()))

    network = functools.partial(
        ppo_networks.make_ppo_networks,
        policy_hidden_layer_sizes=tuple(s["hidden"]),
        value_hidden_layer_sizes=tuple(s["hidden"]),
    )
    t0 = time.perf_counter()
    brax_ppo.train(
        environment=env,
        num_timesteps=total,
        episode_length=100,
        num_envs=s["num_envs"],
        unroll_length=s["rollout_len"],
        batch_size=s["num_envs"] // s["minibatches"],
        num_minibatches=s["minibatches"],
        num_updates_per_batch=s["epochs"],
        learning_rate=s["learning_rate"],
        entropy_cost=0.0,
        discounting=s["gamma"],
        gae_lambda=s["gae_lambda"],
        clipping_epsilon=s["clip_eps"],
        normalize_observations=True,
        max_grad_norm=s["max_grad_norm"],
        num_evals=chunks + 2,
        num_eval_envs=128,
        network_factory=network,
        progress_fn=progress,
        seed=0,
    )
    # progress at step 0 (eval only), after the first epoch (compile), then steady epochs
    (s1, t1), (s2, t2) = times[1], times[-1]
    return {
        "compile_s": t1 - t0,
        "steady_s": t2 - t1,
        "env_steps_per_s": (s2 - s1) / (t2 - t1),
        "steps_timed": s2 - s1,
    }


def bundled(env_name: str, obs: str, settings: dict) -> tuple[dict, PPOConfig]:
    """Env options and PPO config as ``mjx-reach train`` resolves them for this env and obs at
    GPU scale (the bundled reward, gamma, ... of ``train/hparams/ppo.yaml``), then ``settings``."""
    run = RunConfig(algo="ppo", env=env_name, platform="gpu")
    layers = [("bench/ppo.py", {"obs": obs, **settings})]
    run, cfg = resolve(PPOConfig, run, layers, env_name, obs)
    return run.env_kwargs(), cfg


def time_to_success(
    env_name, obs, settings, target=0.95, radius="5mm", limit_s=120.0, seeds=1, hyper_batch=None
) -> dict:
    """Wall time (compile and evaluation included) until the deterministic SR@radius (100
    episodes after every chunk, ``train.loop.evaluator``) reaches ``target``."""
    env_options, cfg = bundled(env_name, obs, settings)
    cfg = cfg.with_budget(int(limit_s * 3e7))
    trainer = PPO(make_env(env_name, env_options), cfg)
    n = seeds if hyper_batch is None else len(next(iter(hyper_batch.values())))
    hyper, keys = batched(hyper_batch or cfg.hyper(), n)
    evaluate = loop.evaluator(trainer, env_name, env_options, 100)
    t0 = time.perf_counter()
    history, reached = [], [None] * n

    def progress(update) -> None:
        sr = [m[f"success_{radius}"] for m in evaluate(update.state).metrics()]
        elapsed = time.perf_counter() - t0
        history.append({"wall_s": elapsed, "env_steps": update.env_steps, "sr": sr})
        for i in range(n):
            if reached[i] is None and sr[i] >= target:
                reached[i] = {"wall_s": elapsed, "env_steps": update.env_steps}

    def done(_) -> bool:
        return time.perf_counter() - t0 >= limit_s or all(r is not None for r in reached)

    chunks = loop.num_chunks(trainer, cfg.total_updates * cfg.steps_per_update)
    loop.train(trainer, hyper, keys, chunks, progress_fn=progress, should_stop=done)
    return {
        "env": env_name,
        "obs": obs,
        "target": f"SR@{radius} >= {target}",
        "reached": reached,
        "final_sr": history[-1]["sr"],
        "history": history[-5:],
    }


def sweep_hypers(base: PPOConfig) -> dict:
    """A grid of dynamic hyperparameters trained together in one program."""
    grid = [(lr, ls, rs) for lr in (3e-4, 1e-3) for ls in (-1.0, -2.0) for rs in (1.0, 10.0)]
    out = {k: [] for k in base.hyper()}
    for lr, ls, rs in grid:
        h = dataclasses.replace(base, learning_rate=lr, init_log_std=ls, reward_scale=rs).hyper()
        for k, v in h.items():
            out[k].append(v)
    return {k: jnp.stack(v) for k, v in out.items()}, grid


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/bench/ppo.json")
    parser.add_argument("--tiny", action="store_true", help="CPU smoke test at tiny sizes")
    parser.add_argument("--cpu", action="store_true", help="the CPU default PPO sizes")
    parser.add_argument("--limit", type=float, default=90.0, help="seconds per success search")
    parser.add_argument("--skip", default="", help="comma-separated sections to skip")
    args = parser.parse_args()
    settings = TINY if args.tiny else CPU if args.cpu else GPU
    skip = set(args.skip.split(","))
    result = {
        "device": str(jax.devices()[0].device_kind),
        "jax": jax.__version__,
        "settings": settings,
    }

    def save():
        with open(args.out, "w") as f:
            json.dump(result, f, indent=2, default=float)

    if "throughput" not in skip:
        result["ours"] = throughput("WidowxReach-Fixed-v0", "paper", settings)
        print("ours", result["ours"], flush=True)
        result["brax"] = brax_throughput("WidowxReach-Fixed-v0", "paper", settings)
        print("brax", result["brax"], flush=True)
        result["ratio_vs_brax"] = (
            result["ours"]["env_steps_per_s"] / result["brax"]["env_steps_per_s"]
        )
        save()
    if "seeds" not in skip:
        result["seeds"] = [
            throughput("WidowxReach-Fixed-v0", "paper", settings, seeds=s, chunks=2)
            for s in ((1, 2) if args.tiny else (1, 10, 100))
        ]
        print("seeds", result["seeds"], flush=True)
        save()
    if "success" not in skip:
        limit = 10.0 if args.tiny else args.limit
        for env_name, obs in (
            ("WidowxReach-Fixed-v0", "paper"),
            ("WidowxReach-Random-v0", "goal_base"),
            ("WidowxReach-Random-v0", "goal"),
        ):
            r = time_to_success(env_name, obs, settings, limit_s=limit)
            result.setdefault("success", []).append(r)
            print("success", {k: v for k, v in r.items() if k != "history"}, flush=True)
            save()
    if "sweep" not in skip:
        base = bundled("WidowxReach-Random-v0", "goal", settings)[1]
        hyper, grid = sweep_hypers(base)
        r = time_to_success(
            "WidowxReach-Random-v0",
            "goal",
            settings,
            limit_s=10.0 if args.tiny else args.limit,
            hyper_batch=hyper,
        )
        r["grid"] = [dict(learning_rate=a, init_log_std=b, reward_scale=c) for a, b, c in grid]
        result["sweep"] = r
        print("sweep", {k: v for k, v in r.items() if k != "history"}, flush=True)
        save()
    save()


if __name__ == "__main__":
    main()
