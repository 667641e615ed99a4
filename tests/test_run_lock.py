"""One writer per run: while a process trains a run, a second train, resume or eval of it is
refused naming the first (pid and command); the lock is the OS's (flock), so a SIGKILLed
trainer leaves nothing that blocks the resume."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tiny import CHUNK, TINY

from mjx_reach import rundir
from train import runner
from train.cli import main

ROOT = Path(__file__).resolve().parents[1]

HOLD = """
import sys, time
from pathlib import Path
from mjx_reach import rundir
with rundir.writer(Path(sys.argv[1])):
    print("locked", flush=True)
    time.sleep(600)
"""


def _busy(capsys, argv, pid) -> str:
    assert main(argv) == 2, argv
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is being written by pid" in err[0], err
    assert f"pid {pid} " in err[0]
    return err[0]


def test_a_held_run_refuses_other_writers_and_frees_itself_when_killed(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    rundir.mark(run)
    (run / "summary.json").write_text("{}")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(run)], env=env, stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        runs = ["--run", "run", "--runs-dir", str(tmp_path)]
        _busy(capsys, ["train", *runs, "--overwrite"], holder.pid)
        line = _busy(capsys, ["train", "--resume", *runs], holder.pid)
        assert "wait for it to end" in line
        _busy(capsys, ["eval", *runs], holder.pid)
        assert (run / "summary.json").read_text() == "{}"  # --overwrite deleted nothing
        holder.send_signal(signal.SIGKILL)
        holder.wait(timeout=60)
        with rundir.writer(run):  # the OS released the dead holder's lock
            assert json.loads((run / rundir.LOCK).read_text())["pid"] == os.getpid()
    finally:
        holder.kill()
        holder.wait()


@pytest.mark.slow
def test_resume_while_training_is_refused_and_works_after_sigkill(tmp_path, capsys):
    """A real trainer: a concurrent resume and a second start of the same run are refused
    naming its pid and command line; after SIGKILL (mid-training, maybe mid-save) the
    resume continues from the last intact checkpoint."""
    run_dir = tmp_path / "long"
    cmd = [sys.executable, "-m", "train.cli", "train", "--run", "long"]
    cmd += ["--runs-dir", str(tmp_path), "--steps", str(10_000 * CHUNK), "--quiet"]
    cmd += ["--set", "checkpoint_interval_s=0"]
    for item in TINY:
        cmd += ["--set", item]
    env = {**os.environ, "JAX_COMPILATION_CACHE_DIR": str(ROOT / ".jax_cache")}
    proc = subprocess.Popen(
        cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    try:
        deadline = time.monotonic() + 600
        while not runner.has_checkpoint(run_dir):
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline, "no checkpoint within 10 minutes"
            time.sleep(0.2)
        runs = ["--run", "long", "--runs-dir", str(tmp_path), "--quiet"]
        line = _busy(capsys, ["train", "--resume", *runs], proc.pid)
        assert "mjx-reach train --run long" in line  # the holder's command
        _busy(capsys, ["train", *runs, "--overwrite"], proc.pid)
        assert proc.poll() is None  # the refused writers left the trainer alone
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        proc.kill()
        proc.wait()
    done = max(int(p.name) for p in (run_dir / "checkpoints").iterdir() if p.name.isdigit())
    assert main(["train", "--resume", *runs, "--steps", str((done + 2) * CHUNK)]) == 0
    with open(run_dir / "seed_0" / "curve.csv", newline="") as f:
        steps = [int(float(row["env_steps"])) for row in csv.DictReader(f)]
    assert steps == list(range(CHUNK, (done + 2) * CHUNK + 1, CHUNK))  # each row once, in order
    assert (run_dir / "summary.json").is_file()
