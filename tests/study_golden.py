"""Digest of a tiny study cell's raw outputs, and the committed digests the refactors must keep.

``digest(cell_dir)`` reduces a cell's numbers (per-seed evaluation in both modes, the trials'
values, the tuned values, every array of the best seed's policy file) to plain floats. The
committed file was written before the front-door/validation/forward-pass refactors by
``python -m tests.study_golden`` (rewritten when TD3's actor step dropped its unused second
critic, which moved the HER cell's last bits, on an AVX-512 VP2INTERSECT EPYC, and when the
off-policy update loop became a ``while_loop``, whose fusions moved the HER cell's last bits
again: 22 numbers, none beyond 1e-4 relative) and records
the CPU, its vector instruction sets and the jaxlib it ran on: on the same three the digest must
match bit for bit; elsewhere XLA's code generation (AVX-512 vs AVX2 kernels, or another AVX-512
generation) may change the last bits, so the comparison allows 1e-4 relative there (of the L1
norm for a policy array's sum, which may cancel to near zero).
"""

from __future__ import annotations

import csv
import hashlib
import json
import sys
from pathlib import Path

import numpy as np

GOLDEN = Path(__file__).with_name("data") / "study_golden.json"
CELLS = {
    "ppo_env1": ["--algos", "ppo", "--envs", "env1"],
    "td3_her_env2": ["--algos", "td3_her", "--envs", "env2"],
}
"""One on-policy cell (stochastic evaluation, Env1) and one HER cell (dict observation, Env2)."""


VECTOR_ISA = ("avx", "fma", "f16c", "amx", "vnni")
"""Prefixes/parts of the /proc/cpuinfo flags whose presence changes XLA's CPU kernels."""


def machine() -> dict:
    """What decides the last bits: the CPU model (``train.study.machine``'s), its vector
    instruction sets and the jaxlib version. A virtual machine's model name ("AMD EPYC") hides
    the generation, and XLA targets the host's instruction sets (an EPYC with AVX-512
    VP2INTERSECT rounds differently from one without), so the flags are part of it."""
    import jaxlib

    from train.study import machine as cell_machine

    cpuinfo = Path("/proc/cpuinfo")
    lines = cpuinfo.read_text().splitlines() if cpuinfo.is_file() else []
    flags = next((x.split(":", 1)[1].split() for x in lines if x.startswith("flags")), [])
    isa = sorted(f for f in flags if any(part in f for part in VECTOR_ISA))
    return {"cpu": cell_machine()["cpu"], "isa": isa, "jaxlib": jaxlib.__version__}


def digest(cell_dir: Path) -> dict:
    """The cell's numbers as plain floats (NaN as None), keyed by where they come from."""
    ev = json.loads((cell_dir / "eval.json").read_text())
    out = {}
    for mode in ("deterministic", "stochastic", "random"):
        for seed, metrics in sorted(ev[mode].items()):
            for name, value in sorted(metrics.items()):
                out[f"eval/{mode}/{seed}/{name}"] = _num(value)
    tune = json.loads((cell_dir / "tune.json").read_text())
    out["tune/best_value"] = _num(tune["best_value"])
    for name, value in sorted(tune["best_params"].items()):
        out[f"tune/best/{name}"] = _num(value)
    with open(cell_dir / "trials.csv", newline="") as f:
        for row in csv.DictReader(f):
            for name, value in row.items():
                if name not in ("number", "state"):
                    out[f"trial/{row['number']}/{name}"] = _num(float(value) if value else None)
    with np.load(cell_dir / "best_policy.npz") as npz:
        for name in sorted(npz.files):
            if npz[name].dtype.kind == "f":
                arr = np.ascontiguousarray(npz[name])
                out[f"policy/{name}/sha256"] = hashlib.sha256(arr.tobytes()).hexdigest()
                out[f"policy/{name}/sum"] = float(arr.astype(np.float64).sum())
                out[f"policy/{name}/abs_sum"] = float(np.abs(arr.astype(np.float64)).sum())
    return out


def _num(value):
    if value is None:
        return None
    value = float(value)
    return None if value != value else value


def run_cells(tmp: Path) -> dict:
    """Run every golden cell at ``--tiny`` scale under ``tmp``; return their digests."""
    from train import cli

    digests = {}
    for name, args in CELLS.items():
        argv = ["study", "--tiny", "--families", "study", *args, "--work", str(tmp / "runs")]
        argv += ["--out", str(tmp / "out")]
        if cli.main(argv) != 0:
            raise RuntimeError(f"tiny study cell {name} failed")
        digests[name] = digest(tmp / "out" / name)
    return digests


def compare(expected: dict, got: dict, exact: bool) -> list[str]:
    """The keys whose values differ (bit for bit when ``exact``, else beyond 1e-4 relative)."""
    bad = []
    for key in sorted(set(expected) | set(got)):
        a, b = expected.get(key, "missing"), got.get(key, "missing")
        if a == b:
            continue
        if not exact and isinstance(a, float) and isinstance(b, float):
            scale = max(abs(a), abs(b), 1e-6)
            if key.endswith("/sum"):  # a sum of mixed signs cancels: relative to the L1 norm
                l1 = expected.get(key.removesuffix("sum") + "abs_sum")
                scale = max(scale, l1 if isinstance(l1, float) else 0.0)
            if abs(a - b) <= 1e-4 * scale:
                continue
        if not exact and key.endswith("/sha256"):
            continue  # the sums beside them are compared to the tolerance
        bad.append(f"{key}: expected {a}, got {b}")
    return bad


if __name__ == "__main__":
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        cells = run_cells(Path(tmp))
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(json.dumps({"machine": machine(), "cells": cells}, indent=1) + "\n")
    print(f"wrote {GOLDEN} ({sum(map(len, cells.values()))} numbers)", file=sys.stderr)
