"""Env-steps/s of the batched JAX env beside the raw ceilings of the same model, in one run.

Each case is one jitted ``lax.scan`` over ``steps`` batched steps, random inputs drawn inside the
scan. The env cases step ``jax.vmap(AutoReset(env).step)`` (reset included, random goals); the raw
cases are what the env cannot beat: the chain FK and ``mjx.kinematics`` over random joints
(kinematic mode) and ``substeps`` ``mjx.step`` calls per env step with random controls (position
mode). Compile time (AOT ``lower().compile()``) is timed apart from the steady state (best of
``--reps`` calls, each ended by ``block_until_ready``).

    python bench/env_throughput.py --cpu-only          # make bench: 64 envs, < 2 min on 2 cores
    python bench/env_throughput.py --out runs/bench.json
"""

from __future__ import annotations

import argparse
import datetime
import json
import time
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

MODES = ("kinematic", "position")
# Measured first, so a run cut short by --time-limit still checks the targets.
PRIORITY = ((16384, "kinematic"), (65536, "kinematic"), (16384, "position"))


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cpu-only", action="store_true", help="CPU, 64 envs, small step counts")
    p.add_argument("--modes", nargs="+", choices=MODES, default=list(MODES))
    p.add_argument(
        "--cases", nargs="+", help="only these cases (env, chain_fk, mjx_kinematics, ...)"
    )
    p.add_argument("--sizes", nargs="+", type=int, help="parallel envs (default 1k..64k)")
    p.add_argument("--kinematic-steps", type=int, help="env steps per call, kinematic mode")
    p.add_argument("--position-steps", type=int, help="env steps per call, position mode")
    p.add_argument("--reps", type=int, default=3, help="timed calls per case (best is kept)")
    p.add_argument("--time-limit", type=float, default=0.0, help="skip cases after this many s")
    p.add_argument("--out", type=Path, help="JSON results (a .md table is written beside it)")
    args = p.parse_args()
    if args.cpu_only:
        jax.config.update("jax_platforms", "cpu")
    args.sizes = args.sizes or ([64] if args.cpu_only else [1024, 4096, 16384, 65536])
    args.kinematic_steps = args.kinematic_steps or (100 if args.cpu_only else 1000)
    args.position_steps = args.position_steps or (2 if args.cpu_only else 4)
    return args


def timed(body: Callable, carry, steps: int, reps: int) -> dict:
    """Compile ``steps`` scanned calls of ``body``, then time them; seconds per call."""

    def rollout(carry):
        return jax.lax.scan(lambda c, _: (body(c), None), carry, None, length=steps)[0]

    t0 = time.perf_counter()
    compiled = jax.jit(rollout, donate_argnums=0).lower(carry).compile()
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    carry = jax.block_until_ready(compiled(carry))
    first_s = time.perf_counter() - t0
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        carry = jax.block_until_ready(compiled(carry))
        best = min(best, time.perf_counter() - t0)
    finite = all(
        bool(jnp.all(jnp.isfinite(x)))
        for x in jax.tree.leaves(carry)
        if jnp.issubdtype(x.dtype, jnp.floating)
    )
    return {"compile_s": compile_s, "first_run_s": first_s, "call_s": best, "finite": finite}


def uniform(key, n: int, low, high) -> jax.Array:
    low, high = np.asarray(low, np.float32), np.asarray(high, np.float32)
    return jax.random.uniform(key, (n, low.size), minval=low, maxval=high)


def env_case(mode: str, n: int):
    """``jax.vmap(AutoReset(env).step)`` with random actions; carry (state, key)."""
    import mjx_reach
    from mjx_reach.wrappers import AutoReset

    env = AutoReset(mjx_reach.make("WidowxReach-Random-v0", dynamics=mode))
    step = jax.vmap(env.step)
    ones = np.ones(env.action_size)

    def body(carry):
        state, key = carry
        key, sub = jax.random.split(key)
        return step(state, uniform(sub, n, -ones, ones)), key

    key = jax.random.key(0)
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(key, n))
    return body, (state, key)


def fk_case(n: int):
    """Raw ceiling: the chain FK over random arm joints."""
    from mjx_reach import task
    from mjx_reach.model import chain

    fk = jax.vmap(chain().end_effector)

    def body(carry):
        acc, key = carry
        key, sub = jax.random.split(key)
        return acc + fk(uniform(sub, n, task.TARGET_LOW, task.TARGET_HIGH)), key

    return body, (jnp.zeros((n, 3)), jax.random.key(0))


def kinematics_case(n: int):
    """Raw ceiling: ``mjx.kinematics`` over random joints, reading the EE site."""
    from mujoco import mjx

    from mjx_reach.model import load_model

    model = load_model()
    m, d0 = mjx.put_model(model), mjx.make_data(model)
    site = model.site("ee").id
    kin = jax.vmap(lambda q: mjx.kinematics(m, d0.replace(qpos=q)).site_xpos[site])

    def body(carry):
        acc, key = carry
        key, sub = jax.random.split(key)
        q = uniform(sub, n, model.jnt_range[:, 0], model.jnt_range[:, 1])
        return acc + kin(q), key

    return body, (jnp.zeros((n, 3)), jax.random.key(0))


def physics_case(n: int):
    """Raw ceiling: ``substeps`` ``mjx.step`` calls per env step, random controls."""
    from mujoco import mjx

    from mjx_reach import env_config
    from mjx_reach.model import load_model

    cfg = env_config("WidowxReach-Random-v0", dynamics="position")
    model = load_model(cfg.sim_dt)
    m = mjx.put_model(model)
    data = jax.tree.map(lambda x: jnp.broadcast_to(x, (n, *x.shape)), mjx.make_data(model))
    step = jax.vmap(mjx.step, in_axes=(None, 0))
    low, high = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]

    def body(carry):
        data, key = carry
        key, sub = jax.random.split(key)
        data = data.replace(ctrl=uniform(sub, n, low, high))
        data = jax.lax.scan(lambda d, _: (step(m, d), None), data, None, length=cfg.substeps)[0]
        return data, key

    return body, (data, jax.random.key(0))


def fk_error(n: int = 1024) -> dict:
    """Max EE error (m) of the chain FK and ``mjx.kinematics`` on this device vs MuJoCo C (f64)."""
    import mujoco
    from mujoco import mjx

    from mjx_reach.model import chain, load_model

    model = load_model()
    rng = np.random.default_rng(0)
    q = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1], (n, model.nq))
    data, truth = mujoco.MjData(model), np.empty((n, 3))
    for i in range(n):
        data.qpos[:] = q[i]
        mujoco.mj_kinematics(model, data)
        truth[i] = data.site("ee").xpos
    qf = jnp.asarray(q, jnp.float32)
    fk = jax.jit(jax.vmap(chain().end_effector))(qf)
    m, d0 = mjx.put_model(model), mjx.make_data(model)
    kin = jax.jit(jax.vmap(lambda q: mjx.kinematics(m, d0.replace(qpos=q)).site_xpos))(qf)
    site = model.site("ee").id
    return {
        "chain_fk_max_err_m": float(np.abs(np.asarray(fk) - truth).max()),
        "mjx_kinematics_max_err_m": float(np.abs(np.asarray(kin)[:, site] - truth).max()),
    }


def cases(mode: str) -> dict[str, Callable]:
    if mode == "kinematic":
        return {
            "env": lambda n: env_case(mode, n),
            "chain_fk": fk_case,
            "mjx_kinematics": kinematics_case,
        }
    return {"env": lambda n: env_case(mode, n), "mjx_step": physics_case}


def run(args) -> list[dict]:
    """Measure every (mode, size, case); print each row as it lands."""
    start = time.perf_counter()
    order = [(n, m) for n, m in PRIORITY if n in args.sizes and m in args.modes]
    order += [(n, m) for m in args.modes for n in args.sizes if (n, m) not in order]
    rows = []
    for n, mode in order:
        steps = args.kinematic_steps if mode == "kinematic" else args.position_steps
        for name, make in cases(mode).items():
            if args.cases and name not in args.cases:
                continue
            if args.time_limit and time.perf_counter() - start > args.time_limit:
                print(f"skipped {mode} {name} n={n}: past --time-limit", flush=True)
                continue
            body, carry = make(n)
            row = {
                "mode": mode,
                "case": name,
                "num_envs": n,
                "steps": steps,
                **timed(body, carry, steps, args.reps),
            }
            row["env_steps_per_s"] = n * steps / row["call_s"]
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


def table(rows: list[dict]) -> str:
    """Markdown, one line per case; raw cases carry the ratio env / raw at the same size."""
    lines = [
        "| mode | envs | case | steps/call | compile s | env-steps/s | env / raw |",
        "| --- | ---: | --- | ---: | ---: | ---: | ---: |",
    ]
    env = {(r["mode"], r["num_envs"]): r["env_steps_per_s"] for r in rows if r["case"] == "env"}
    for r in sorted(
        rows, key=lambda r: (MODES.index(r["mode"]), r["num_envs"], r["case"] != "env")
    ):
        key, rate = (r["mode"], r["num_envs"]), r["env_steps_per_s"]
        ratio = f"{env[key] / rate:.2f}" if r["case"] != "env" and key in env else ""
        lines.append(
            f"| {r['mode']} | {r['num_envs']} | {r['case']} | {r['steps']} | "
            f"{r['compile_s']:.1f} | {rate:.3g} | {ratio} |"
        )
    return "\n".join(lines)


def targets(rows: list[dict]) -> dict:
    """The two targets: kinematic >= 1e8 env-steps/s at 64k envs; env >= 0.8 x ceiling at 16k."""

    def rate(mode, case, n):
        hit = [
            r["env_steps_per_s"]
            for r in rows
            if (r["mode"], r["case"], r["num_envs"]) == (mode, case, n)
        ]
        return hit[0] if hit else None

    out = {}
    k64 = rate("kinematic", "env", 65536)
    if k64 is not None:
        out["kinematic_64k_ge_1e8"] = k64 >= 1e8
    for mode, ceiling in (("kinematic", "chain_fk"), ("position", "mjx_step")):
        env, raw = rate(mode, "env", 16384), rate(mode, ceiling, 16384)
        if env is not None and raw is not None:
            out[f"{mode}_16k_ge_0.8_{ceiling}"] = env / raw >= 0.8
    return out


def main() -> None:
    args = parse_args()
    device = jax.devices()[0]
    meta = {
        "device": getattr(device, "device_kind", str(device)),
        "platform": device.platform,
        "jax": jax.__version__,
        "date": datetime.date.today().isoformat(),
    }
    meta["fk_error"] = fk_error()
    print(json.dumps(meta), flush=True)
    rows = run(args)
    result = {**meta, "rows": rows, "targets": targets(rows)}
    md = table(rows)
    print(md)
    print(json.dumps(result["targets"]))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1) + "\n")
        args.out.with_suffix(".md").write_text(md + "\n")


if __name__ == "__main__":
    main()
