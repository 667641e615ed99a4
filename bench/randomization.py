"""Env-steps/s of the physics-mode MJX env with and without domain randomisation (issue 8:
randomisation may cost at most 15 %).

Each case is one jitted ``lax.scan`` over ``--steps`` steps of ``jax.vmap(AutoReset(env).step)``
with random actions drawn inside the scan (auto-reset, and so fresh randomisation draws,
included). ``nominal`` is the registered env; ``sensors`` adds quantisation, latency, noise,
offsets and backlash; ``full`` adds the per-env physics model (gains, damping, friction,
armature, masses). Compile time is reported apart from the best of ``--reps`` timed calls.

    python bench/randomization.py --tiny             # CPU, 8 envs, a couple of steps
    python bench/randomization.py --out runs/bench_randomization.json   # GPU, 4k..16k envs
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax


def cases() -> dict[str, dict]:
    """The measured env options: ``sensors`` and ``full`` are the robustness table's presets
    (``eval.robustness.PRESET``, plus ``PHYSICS_PRESET``), imported after ``--tiny`` picks
    the CPU."""
    from eval.robustness import PHYSICS_PRESET, PRESET

    return {"nominal": {}, "sensors": PRESET, "full": {**PRESET, **PHYSICS_PRESET}}


TARGET = 0.15


def parse_args() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tiny", action="store_true", help="CPU, 8 envs, 2 steps (a smoke run)")
    p.add_argument("--sizes", nargs="+", type=int, help="parallel envs (default 4096 16384)")
    p.add_argument("--steps", type=int, help="env steps per timed call (default 20)")
    p.add_argument("--reps", type=int, default=3, help="timed calls per case (best is kept)")
    p.add_argument("--out", type=Path, help="JSON results")
    args = p.parse_args()
    if args.tiny:
        jax.config.update("jax_platforms", "cpu")
    args.sizes = args.sizes or ([8] if args.tiny else [4096, 16384])
    args.steps = args.steps or (2 if args.tiny else 20)
    return args


def measure(options: dict, n: int, steps: int, reps: int) -> dict:
    """Compile and time ``steps`` batched auto-reset steps of ``n`` physics-mode envs."""
    import mjx_reach
    from mjx_reach.wrappers import AutoReset

    env = AutoReset(mjx_reach.make("WidowxReach-Random-v0", dynamics="position", **options))

    def rollout(carry):
        def body(carry, _):
            state, key = carry
            key, sub = jax.random.split(key)
            action = jax.random.uniform(sub, (n, env.action_size), minval=-1.0)
            return (jax.vmap(env.step)(state, action), key), None

        return jax.lax.scan(body, carry, None, length=steps)[0]

    key = jax.random.PRNGKey(0)
    carry = (jax.jit(jax.vmap(env.reset))(jax.random.split(key, n)), key)
    t0 = time.perf_counter()
    compiled = jax.jit(rollout).lower(carry).compile()
    compile_s = time.perf_counter() - t0
    carry = jax.block_until_ready(compiled(carry))
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        carry = jax.block_until_ready(compiled(carry))
        best = min(best, time.perf_counter() - t0)
    return {"envs": n, "compile_s": compile_s, "steps_per_s": n * steps / best}


def main() -> None:
    args = parse_args()
    results = []
    for n in args.sizes:
        row = {"envs": n, "device": jax.devices()[0].device_kind}
        for name, options in cases().items():
            m = measure(options, n, args.steps, args.reps)
            row[f"{name}_steps_per_s"] = m["steps_per_s"]
            row[f"{name}_compile_s"] = m["compile_s"]
        for name in ("sensors", "full"):
            row[f"{name}_cost"] = 1.0 - row[f"{name}_steps_per_s"] / row["nominal_steps_per_s"]
        row["meets_target"] = row["full_cost"] <= TARGET
        results.append(row)
        print(
            f"{n:>6} envs: nominal {row['nominal_steps_per_s']:,.0f}/s  sensors "
            f"{row['sensors_steps_per_s']:,.0f}/s ({row['sensors_cost']:+.1%})  full "
            f"{row['full_steps_per_s']:,.0f}/s ({row['full_cost']:+.1%}; target ≤ {TARGET:.0%})"
        )
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(results, indent=2))
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
