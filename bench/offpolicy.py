"""Off-policy trainers on the GPU: throughput, wall time to success on Env2, Brax SAC beside ours.

Three parts, one run, one JSON (and a Markdown table) under ``--out``:

1. throughput: env-steps/s and gradient-steps/s of every algorithm with its bundled Env2
   settings (steady state, compile timed apart);
2. time to success: ``sac_her`` and ``td3_her`` on Env2 (bundled obs, kinematic), deterministic
   evaluation (100 episodes) after every chunk; the training wall time (evaluation excluded)
   at which SR@20mm >= 0.95 and SR@5mm >= 0.95 first hold (``TARGETS``), up to
   ``--time-limit`` s each;
3. Brax SAC (``brax.training.agents.sac.train``) on the same env through
   ``mjx_reach.wrappers.brax_env`` with our SAC's settings (envs, batch, UTD, network, gamma,
   reward scale, buffer), its env-steps/s measured between progress callbacks.

    python bench/offpolicy.py --out runs/bench_offpolicy          # GPU
    python bench/offpolicy.py --cpu --skip-brax --out runs/bench/offpolicy_cpu  # CPU scale
    python bench/offpolicy.py --tiny --out /tmp/bench_offpolicy   # CPU, end-to-end check
"""

from __future__ import annotations

import argparse
import functools
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp

ENV = "WidowxReach-Random-v0"
ALGOS = ("sac", "td3", "ddpg", "sac_her", "td3_her")
TARGETS = {"success_20mm": 0.95, "success_5mm": 0.95}
"""Issue 32's Env2 targets (issue 6 stopped at SR@5 0.8: docs/bench/offpolicy_h100.json)."""
CURVE_KEYS = ("success_50mm", "success_20mm", "success_5mm")
CPU = {"platform": "cpu", "iterations_per_chunk": 125}
"""``--cpu``: the CPU profile (``train.platform.CPU_PROFILE``), 2,000 env steps a chunk."""
TINY = dict(
    num_envs=8,
    batch_size=32,
    buffer_size=4000,
    learning_starts=64,
    hidden=(16, 16),
    iterations_per_chunk=4,
)


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, required=True, help="directory for results.json/.md")
    p.add_argument("--tiny", action="store_true", help="CPU, tiny sizes: checks it runs")
    p.add_argument("--cpu", action="store_true", help="CPU, the CPU profile (train/platform.py)")
    p.add_argument("--algos", nargs="+", choices=ALGOS, default=list(ALGOS))
    p.add_argument("--chunks", type=int, default=5, help="timed chunks per throughput case")
    p.add_argument("--time-limit", type=float, default=300.0, help="s per time-to-success run")
    p.add_argument("--brax-steps", type=int, default=2_000_000, help="env steps of Brax SAC")
    p.add_argument("--skip-brax", action="store_true")
    p.add_argument("--sb3", type=Path, help="bench/sb3_baseline.py JSON: speed-up at its success")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a bundled setting for every algorithm (repeatable)",
    )
    p.add_argument(
        "--compare-only",
        action="store_true",
        help="no training: add the --sb3 comparison to --out's results.json",
    )
    args = p.parse_args()
    if args.tiny or args.cpu:
        jax.config.update("jax_platforms", "cpu")
    from train.config import parse_set

    args.scale = {**(TINY if args.tiny else CPU if args.cpu else {}), **parse_set(args.set)}
    if args.tiny:
        args.chunks, args.time_limit, args.brax_steps = 2, 20.0, 2000
    return args


def make_trainer(algo: str, scale: dict):
    """Trainer and config of ``algo`` on Env2 with the bundled YAML (``scale`` on top)."""
    from train.algos import trainer_class
    from train.common import make_env
    from train.config import RunConfig, bundled_obs, resolve

    cls = trainer_class(algo)
    obs = bundled_obs(algo, ENV)
    overrides = [{"obs": obs}, scale]
    run, cfg = resolve(cls.Config, RunConfig(algo=algo, env=ENV), overrides, ENV, obs)
    return cls(make_env(ENV, run.env_kwargs()), cfg), run


def run_loop(trainer, progress_fn, stop, chunks: int = 1 << 40):
    """One seed through the training loop every trainer uses (``train.loop``)."""
    from train import loop

    hyper = jax.tree.map(lambda x: x[None], trainer.cfg.hyper())
    keys = jax.random.PRNGKey(0)[None]
    return loop.train(trainer, hyper, keys, chunks, progress_fn=progress_fn, should_stop=stop)


def throughput(algo: str, args) -> dict:
    """Steady-state env-steps/s and gradient-steps/s (compilation and the random warm-up
    before ``learning_starts`` excluded)."""
    trainer, _ = make_trainer(algo, args.scale)
    cfg = trainer.cfg
    timed: list = []  # (seconds, grad steps) of the chunks after the warm-up

    def progress(update) -> None:
        if int(update.state.env_steps[0]) - trainer.steps_per_chunk >= cfg.learning_starts:
            timed.append((update.seconds, int(update.state.grad_steps[0])))

    result = run_loop(trainer, progress, lambda _: len(timed) > args.chunks)
    wall = sum(seconds for seconds, _ in timed[1:])
    grads = timed[-1][1] - timed[0][1]
    return {
        "algo": algo,
        "num_envs": cfg.num_envs,
        "batch_size": cfg.batch_size,
        "utd": cfg.grad_steps / cfg.collect_steps,
        "compile_s": result.compile_s,
        "env_steps_per_s": args.chunks * trainer.steps_per_chunk / wall,
        "grad_steps_per_s": grads / wall,
    }


def time_to_success(algo: str, args) -> dict:
    """Training wall time until both ``TARGETS`` hold in the deterministic evaluation (100
    episodes after every chunk, ``train.loop.evaluator``; its time excluded)."""
    from train import loop

    trainer, run = make_trainer(algo, args.scale)
    evaluate = loop.evaluator(trainer, ENV, run.env_kwargs(), 100)
    train_wall, reached, curve = [0.0], {}, []

    def progress(update) -> None:
        train_wall[0] += update.seconds
        m = evaluate(update.state).metrics()[0]
        row = {
            "wall_s": train_wall[0],
            "env_steps": update.env_steps,
            **{k: float(m[k]) for k in CURVE_KEYS},
        }
        curve.append(row)
        for key, target in TARGETS.items():
            if key not in reached and row[key] >= target:
                reached[key] = {"wall_s": row["wall_s"], "env_steps": row["env_steps"]}

    def done(_) -> bool:
        return train_wall[0] >= args.time_limit or len(reached) == len(TARGETS)

    result = run_loop(trainer, progress, done)
    both = len(reached) == len(TARGETS)
    return {
        "algo": algo,
        "env": ENV,
        "obs": trainer.env.config.obs,
        "compile_s": result.compile_s,
        "reached": reached,
        "wall_s_to_targets": max(r["wall_s"] for r in reached.values()) if both else None,
        "curve": curve,
    }


def patch_device_put_replicated() -> None:
    """brax 0.14.2 calls ``jax.device_put_replicated``, gone from recent JAX: put it back."""
    if hasattr(jax, "device_put_replicated"):
        return

    def device_put_replicated(x, devices):
        return jax.tree.map(lambda a: jnp.broadcast_to(a, (len(devices),) + jnp.shape(a)), x)

    jax.device_put_replicated = device_put_replicated


def brax_sac(args) -> dict:
    """Brax SAC on Env2 (its bundled obs) with our SAC's settings; steady env-steps/s."""
    from brax.training.agents.sac import networks as sac_networks
    from brax.training.agents.sac import train as sac_train

    import mjx_reach
    from mjx_reach.wrappers import brax_env

    patch_device_put_replicated()
    trainer, run = make_trainer("sac", args.scale)
    cfg = trainer.cfg
    env = brax_env(mjx_reach.make(ENV, **run.env_kwargs()))
    marks = []
    network = functools.partial(sac_networks.make_sac_networks, hidden_layer_sizes=cfg.hidden)
    t_start = time.perf_counter()
    sac_train.train(
        environment=env,
        num_timesteps=args.brax_steps,
        episode_length=trainer.env.episode_length,
        num_envs=cfg.num_envs,
        num_eval_envs=16 if args.tiny else 128,
        batch_size=cfg.batch_size,
        grad_updates_per_step=cfg.grad_steps // cfg.collect_steps,
        learning_rate=cfg.actor_lr,
        discounting=cfg.gamma,
        reward_scaling=cfg.reward_scale,
        tau=cfg.tau,
        normalize_observations=cfg.normalize_obs,
        min_replay_size=cfg.learning_starts,
        max_replay_size=cfg.buffer_size,
        num_evals=6,
        network_factory=network,
        progress_fn=lambda step, metrics: marks.append((step, time.perf_counter())),
    )
    (s0, t0), (s1, t1) = marks[1], marks[-1]  # marks[0] is before training, [1] after compile
    return {
        "num_envs": cfg.num_envs,
        "batch_size": cfg.batch_size,
        "utd": cfg.grad_steps / cfg.collect_steps,
        "total_wall_s": time.perf_counter() - t_start,
        "env_steps_per_s": (s1 - s0) / max(t1 - t0, 1e-9),
        "marks": marks,
    }


def versus_sb3(results: dict, sb3: dict) -> list[dict]:
    """For each HER algorithm and success radius: the wall time SB3 (CPU) took to first reach
    its best success there, ours to first reach the same, and their ratio."""
    rows = []
    for ours in results["time_to_success"]:
        for key in CURVE_KEYS:
            level = sb3["best"][key]
            if level <= 0:
                continue
            t_sb3 = next(r["wall_s"] for r in sb3["curve"] if r[key] >= level)
            t_ours = next((r["wall_s"] for r in ours["curve"] if r[key] >= level), None)
            rows.append(
                {
                    "algo": ours["algo"],
                    "metric": key,
                    "level": level,
                    "sb3_wall_s": t_sb3,
                    "ours_wall_s": t_ours,
                    "speedup": t_sb3 / t_ours if t_ours else None,
                }
            )
    return rows


def markdown(results: dict) -> str:
    lines = [
        "| algo | envs | UTD | env-steps/s | grad-steps/s | compile s |",
        "|---|---|---|---|---|---|",
    ]
    for r in results["throughput"]:
        lines.append(
            f"| {r['algo']} | {r['num_envs']} | {r['utd']:g} "
            f"| {r['env_steps_per_s']:,.0f} | {r['grad_steps_per_s']:,.0f} "
            f"| {r['compile_s']:.1f} |"
        )
    if "brax_sac" in results:
        b = results["brax_sac"]
        rate = f"{b['env_steps_per_s']:,.0f}"
        lines.append(f"| brax sac | {b['num_envs']} | {b['utd']:g} | {rate} | | |")
    heads = [f"SR@{k.split('_')[1].removesuffix('mm')} >= {v:g} (s)" for k, v in TARGETS.items()]
    lines += ["", f"| algo | {' | '.join(heads)} | both (s) | compile s |", "|---|---|---|---|---|"]
    for r in results["time_to_success"]:
        cells = [f"{r['reached'][k]['wall_s']:.1f}" if k in r["reached"] else "—" for k in TARGETS]
        both = "—" if r["wall_s_to_targets"] is None else f"{r['wall_s_to_targets']:.1f}"
        lines.append(f"| {r['algo']} | {' | '.join(cells)} | {both} | {r['compile_s']:.1f} |")
    if results.get("vs_sb3"):
        lines += [
            "",
            "| ours | metric | SB3 SAC+HER best | SB3 s (CPU) | ours s | speed-up |",
            "|---|---|---|---|---|---|",
        ]
        for r in results["vs_sb3"]:
            ours = "—" if r["ours_wall_s"] is None else f"{r['ours_wall_s']:.1f}"
            speed = "—" if r["speedup"] is None else f"{r['speedup']:,.1f}×"
            lines.append(
                f"| {r['algo']} | {r['metric']} | {r['level']:.2f} "
                f"| {r['sb3_wall_s']:.0f} | {ours} | {speed} |"
            )
    return "\n".join(lines) + "\n"


def main() -> None:
    args = parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    results = {
        "devices": [str(d) for d in jax.devices()],
        "scale": args.scale,
        "throughput": [],
        "time_to_success": [],
    }

    def save() -> None:  # after every case, so a run cut short keeps what it measured
        (args.out / "results.json").write_text(json.dumps(results, indent=2, default=float))

    if args.compare_only:
        results = json.loads((args.out / "results.json").read_text())
    else:  # time to success first: a run cut short keeps the headline numbers
        for algo in ("sac_her", "td3_her"):
            if algo in args.algos:
                results["time_to_success"].append(time_to_success(algo, args))
                save()
        for algo in args.algos:
            results["throughput"].append(throughput(algo, args))
            save()
        if not args.skip_brax:
            results["brax_sac"] = brax_sac(args)
            ours = next((r for r in results["throughput"] if r["algo"] == "sac"), None)
            if ours:
                brax_rate = results["brax_sac"]["env_steps_per_s"]
                results["sac_vs_brax_env_steps"] = ours["env_steps_per_s"] / brax_rate
            save()
    if args.sb3:
        results["vs_sb3"] = versus_sb3(results, json.loads(args.sb3.read_text()))
        save()
    (args.out / "results.md").write_text(markdown(results))
    print(markdown(results))


if __name__ == "__main__":
    main()
