"""Multi-process training as on several hosts: two ``mjx-reach train --distributed`` processes
on localhost, joined by ``jax.distributed`` (CPU collectives through gloo) with the env batch
split between them, train the same seeds to the same learning curve as one process (PPO: both
also through a stop and ``--resume``), and only process 0 writes the run directory's files (the
other writes its checkpoint shards).
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mjx_reach.errors import ConfigError
from train.parallel import initialize_distributed

TIMEOUT_S = 600  # generous: 3 processes compiling at once on 2 loaded cores
COMMON = (
    "--env WidowxReach-Random-v0 --obs goal --seeds 2 --num-envs 8 --quiet "
    "--set eval_episodes=4 --set checkpoint_interval_s=0 --set hidden=[16,16] "
    "--set episode_length=20"  # episodes end within the run: returns are on the curve
).split()
ALGOS = {
    # 8 envs x 16 steps x 2 updates = 256 env steps a chunk: 3 chunks
    "ppo": "--steps 768 --set rollout_len=16 --set minibatches=2 --set epochs=2 "
    "--set updates_per_chunk=2",
    # 8 envs x 20 iterations = 160 env steps a chunk: 3 chunks, updates from the second on
    "td3": "--steps 480 --set iterations_per_chunk=20 --set learning_starts=160 "
    "--set batch_size=32 --set buffer_size=800 --set grad_steps=2",
}
# curve columns that are not measurements of the run itself
SKIP = {"env_steps", "wall_time"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _train(jobs: list[tuple[list[str], dict]]) -> list[str]:
    """Start every ``mjx-reach`` job (arguments, extra environment variables) at once; their
    outputs. Every process is killed if one fails or they run past the limit."""
    base = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}  # one CPU device each
    procs = []
    try:
        for args, extra in jobs:
            env = {**base, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1", **extra}
            procs.append(
                subprocess.Popen(
                    [sys.executable, "-m", "train.cli", *args],
                    env=env,
                    stdout=subprocess.PIPE,
                    stderr=subprocess.STDOUT,
                    text=True,
                )
            )
        outputs = []
        for p in procs:
            outputs.append(p.communicate(timeout=TIMEOUT_S)[0])
            assert p.returncode == 0, outputs[-1][-3000:]
        return outputs
    finally:
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                p.kill()
            p.wait()


def _pair(port: int) -> list[dict]:
    """The settings of the two processes of a distributed run on localhost."""
    return [
        {
            "JAX_COORDINATOR_ADDRESS": f"127.0.0.1:{port}",
            "JAX_NUM_PROCESSES": "2",
            "JAX_PROCESS_ID": str(k),
        }
        for k in range(2)
    ]


def _curves(run_dir: Path) -> dict[str, list[dict]]:
    out = {}
    for path in sorted(run_dir.glob("seed_*/curve.csv")):
        with open(path, newline="") as f:
            out[path.parent.name] = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    return out


def _files(run_dir: Path) -> set[str]:
    """The run directory's files but the checkpoints' (TensorBoard event files by folder:
    their names hold the host, process id and time)."""
    files = set()
    for path in run_dir.rglob("*"):
        if path.is_file():
            rel = path.relative_to(run_dir)
            if rel.parts[0] != "checkpoints":  # Orbax's internal layout: checked apart
                files.add(str(rel.parent / "events") if rel.parent.name == "tb" else str(rel))
    return files


@pytest.mark.slow
@pytest.mark.parametrize("algo", sorted(ALGOS))
def test_two_processes_train_as_one(algo, tmp_path):
    """PPO runs stop after 2 of their 3 chunks and resume (both processes of the pair)."""
    one, pair = tmp_path / "one" / "r", tmp_path / "two" / "r"
    args = ["train", "--algo", algo, "--run", "r", *COMMON, *ALGOS[algo].split()]
    if algo == "ppo":
        args += ["--steps", "512"]  # the last --steps wins
    single = (args + ["--runs-dir", str(one.parent)], {})
    distributed = args + ["--runs-dir", str(pair.parent), "--distributed"]
    # the reference and the pair run at once: the test waits for the slowest compile only
    _train([single] + [(distributed, env) for env in _pair(_free_port())])
    if algo == "ppo":
        resume = ["train", "--resume", "--run", "r", "--quiet", "--steps", "768"]
        single = (resume + ["--runs-dir", str(one.parent)], {})
        distributed = resume + ["--runs-dir", str(pair.parent), "--distributed"]
        _train([single] + [(distributed, env) for env in _pair(_free_port())])

    # the same curve: every logged quantity of every chunk, to float32 reduction-order error
    curves_one, curves_two = _curves(one), _curves(pair)
    assert sorted(curves_one) == sorted(curves_two) == ["seed_0", "seed_1"]
    assert np.isfinite(curves_one["seed_0"][-1]["return"])
    for seed, rows in curves_one.items():
        assert len(rows) == len(curves_two[seed]) == 3  # process 1 appended no rows
        for a, b in zip(rows, curves_two[seed], strict=True):
            assert a.keys() == b.keys()
            for key in a.keys() - SKIP:
                assert b[key] == pytest.approx(a[key], rel=1e-4, abs=1e-5, nan_ok=True), key
    # the same policies and evaluation
    for seed in ("seed_0", "seed_1"):
        with np.load(one / seed / "policy.npz") as p1, np.load(pair / seed / "policy.npz") as p2:
            for name in p1.files:
                if p1[name].dtype.kind == "f":
                    np.testing.assert_allclose(p2[name], p1[name], rtol=1e-4, atol=1e-5)
    summary_one = json.loads((one / "summary.json").read_text())
    summary_two = json.loads((pair / "summary.json").read_text())
    for key in ("return", "final_distance", "success_50mm"):
        assert summary_two["eval_mean"][key] == pytest.approx(
            summary_one["eval_mean"][key], rel=1e-4, abs=1e-5
        )
    # only process 0 wrote the shared files: the same set as one process, one TensorBoard
    # writer per seed and session, no per-process copies; the checkpoints hold both
    # processes' shards
    assert _files(pair) == _files(one)
    writers = 2 if algo == "ppo" else 1  # PPO ran twice (started, resumed)
    assert all(len(list((pair / s / "tb").iterdir())) == writers for s in ("seed_0", "seed_1"))
    assert sorted(p.name for p in (pair / "checkpoints").iterdir()) == ["2", "3"]
    shards = {p.name for p in (pair / "checkpoints" / "3").rglob("ocdbt.process_*")}
    assert shards == {"ocdbt.process_0", "ocdbt.process_1"}
    devices = [json.loads((d / "versions.json").read_text())["devices"] for d in (one, pair)]
    assert (len(devices[0]), len(devices[1])) == (1, 2)  # the pair saw both processes' CPUs


def test_distributed_settings_are_checked():
    """Bad multi-process settings fail before JAX is asked to connect anywhere."""
    bad = [
        ({"JAX_NUM_PROCESSES": "2"}, "set both"),
        ({"JAX_NUM_PROCESSES": "2", "JAX_PROCESS_ID": "2"}, "must be in 0..JAX_NUM_PROCESSES-1"),
        ({"JAX_NUM_PROCESSES": "two", "JAX_PROCESS_ID": "0"}, "not a whole number"),
        ({"JAX_NUM_PROCESSES": "2", "JAX_PROCESS_ID": "0"}, "HOST:PORT of process 0"),
    ]
    for environ, message in bad:
        with pytest.raises(ConfigError, match=message):
            initialize_distributed(environ)
