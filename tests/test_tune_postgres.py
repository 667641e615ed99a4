"""Tuning on a real database: two ``mjx-reach tune`` commands (as on two machines) share one
study on a throwaway PostgreSQL server; no trial is lost or run twice, pruning works and each
command writes its best-parameters YAML once.

The server comes from the system's PostgreSQL binaries (``initdb``/``postgres`` on PATH, or
Debian's ``/usr/lib/postgresql/<version>/bin``; ``.ci/run`` installs them where missing). It
runs from a temporary directory on a free port with trust authentication for local TCP only.
PostgreSQL refuses to run as root, so as root the server runs as the ``postgres`` system user
(created by the Debian package); the test skips, saying why, only where no server can start.
"""

from __future__ import annotations

import contextlib
import glob
import os
import pwd
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import optuna
import pytest
import yaml

# A sparse-reward trial returns about -100 per episode against about -3 for a dense one, so the
# median pruner stops it at its first chunk with episodes once one dense trial has finished.
SPACE = """
learning_rate: {low: 1.0e-4, high: 1.0e-3, log: true}
reward: {choices: [dense, sparse]}
"""
STUDY = "shared"
ENQUEUED = ["dense", "dense", "sparse", "sparse"]  # trials 0..3: 2 commands x 2 trials
TIMEOUT_S = 600  # generous: 2 loaded cores, several Python processes importing torch and JAX


def _binaries() -> Path | None:
    """The folder of ``initdb`` and ``postgres``: PATH first, then Debian's newest version."""
    found = shutil.which("initdb")
    if found and shutil.which("postgres"):
        return Path(found).resolve().parent
    versions = sorted(
        glob.glob("/usr/lib/postgresql/*/bin/initdb"), key=lambda p: int(Path(p).parts[-3])
    )
    return Path(versions[-1]).parent if versions else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _server_user() -> dict:
    """``subprocess`` arguments that run the server unprivileged (as ``postgres`` under root)."""
    if os.geteuid() != 0:
        return {}
    try:
        entry = pwd.getpwnam("postgres")
    except KeyError:
        pytest.skip(
            "running as root and no 'postgres' user to run PostgreSQL as "
            "(apt-get install postgresql creates it)"
        )
    return {"user": entry.pw_uid, "group": entry.pw_gid}


@pytest.fixture(scope="module")
def postgres_url():
    """``postgresql://`` URL of an empty database on a fresh server, removed afterwards."""
    pytest.importorskip("psycopg", reason="psycopg is the PostgreSQL driver (pip install .[dev])")
    import psycopg

    bin_dir = _binaries()
    if bin_dir is None:
        pytest.skip("no PostgreSQL server binaries (initdb, postgres): apt-get install postgresql")
    as_user = _server_user()
    root = Path(tempfile.mkdtemp(prefix="mjx-reach-pg-"))
    if as_user:
        os.chown(root, as_user["user"], as_user["group"])
    data, log = root / "data", root / "server.log"
    init = subprocess.run(
        [bin_dir / "initdb", "-D", data, "-U", "mjx", "--auth=trust", "--no-sync", "-E", "UTF8"],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        **as_user,
    )
    if init.returncode:
        shutil.rmtree(root, ignore_errors=True)
        pytest.skip(f"initdb failed: {init.stderr.strip().splitlines()[-1:]}")
    port = _free_port()
    with open(log, "w") as out:
        if as_user:
            os.chown(log, as_user["user"], as_user["group"])
        server = subprocess.Popen(
            [
                bin_dir / "postgres",
                "-D",
                data,
                "-p",
                str(port),
                "-h",
                "127.0.0.1",
                "-k",
                root,
                "-c",
                "fsync=off",
            ],
            stdout=out,
            stderr=subprocess.STDOUT,
            **as_user,
        )
    try:
        admin = f"postgresql://mjx@127.0.0.1:{port}/postgres"
        deadline = time.monotonic() + 120
        while True:
            try:
                with psycopg.connect(admin, autocommit=True, connect_timeout=5) as conn:
                    conn.execute("CREATE DATABASE optuna")
                break
            except psycopg.OperationalError:
                if server.poll() is not None or time.monotonic() > deadline:
                    pytest.skip(f"PostgreSQL did not start: {log.read_text()[-500:]}")
                time.sleep(0.5)
        yield f"postgresql://mjx@127.0.0.1:{port}/optuna"
    finally:
        server.send_signal(signal.SIGINT)  # fast shutdown
        try:
            server.wait(timeout=60)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
        shutil.rmtree(root, ignore_errors=True)


def _tune(storage: str, space: Path, study: str, steps: int, log_every: int, *more: str):
    """A tiny SB3 A2C ``mjx-reach tune`` command of 4 trials on ``storage``."""
    return [
        *(sys.executable, "-m", "train.cli", "tune", "--algo", "sb3_a2c", "--trials", "4"),
        *("--steps", str(steps), "--search", str(space), "--set", f"log_every={log_every}"),
        *("--set", "num_envs=2", "--storage", storage, "--study", study, "--eval-episodes", "2"),
        *more,
    ]


def _command(url: str, space: Path, out: Path) -> list[str]:
    return _tune(url, space, STUDY, 400, 100, "--startup-trials", "1", "--warmup-chunks", "0",
                 "--out", str(out))  # fmt: skip


@pytest.mark.slow
def test_two_commands_share_a_postgres_study(postgres_url, tmp_path):
    (tmp_path / "space.yaml").write_text(SPACE)
    study = optuna.create_study(study_name=STUDY, storage=postgres_url, direction="maximize")
    for reward in ENQUEUED:  # fixed values make pruning certain, in any worker order
        study.enqueue_trial({"reward": reward})
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}
    workers = []
    try:
        for k in range(2):  # each "machine" has its own working directory and output path
            cwd = tmp_path / f"machine_{k}"
            cwd.mkdir()
            cmd = _command(postgres_url, tmp_path / "space.yaml", cwd / "best.yaml")
            workers.append(
                subprocess.Popen(
                    cmd,
                    cwd=cwd,
                    env=env,
                    stdout=subprocess.PIPE,
                    stderr=subprocess.STDOUT,
                    text=True,
                )
            )
        outputs = [w.communicate(timeout=TIMEOUT_S)[0] for w in workers]
    finally:
        for w in workers:
            with contextlib.suppress(ProcessLookupError):
                w.kill()
    for w, out in zip(workers, outputs, strict=True):  # a trial told twice would fail one
        assert w.returncode == 0, out[-3000:]

    trials = optuna.load_study(study_name=STUDY, storage=postgres_url).get_trials()
    surplus = [t for t in trials if t.user_attrs.get("surplus")]  # asked for the last place late
    assert all(t.state == optuna.trial.TrialState.FAIL and t.number > 3 for t in surplus)
    trials = [t for t in trials if t not in surplus]
    assert [t.number for t in trials] == [0, 1, 2, 3]  # none lost, none past --trials
    assert [t.params["reward"] for t in trials] == ENQUEUED
    states = [t.state for t in trials]
    assert states == [optuna.trial.TrialState.COMPLETE] * 2 + [optuna.trial.TrialState.PRUNED] * 2
    assert all(len(t.intermediate_values) == 1 for t in trials[2:])  # stopped at its first chunk
    # each trial ran in exactly one command: the trial lines the two commands printed
    ran = [sorted(int(n) for n in re.findall(r"^trial (\d+):", out, re.M)) for out in outputs]
    assert sorted(ran[0] + ran[1]) == [0, 1, 2, 3], ran
    assert all(f"study {STUDY} ({postgres_url}): 4 trials" in out for out in outputs)

    dense_rates = [t.params["learning_rate"] for t in trials[:2]]
    for k, out in enumerate(outputs):  # the best so far when that command finished
        assert out.count("best hyperparameters:") == 1
        tuned = yaml.safe_load((tmp_path / f"machine_{k}" / "best.yaml").read_text())
        tuned = tuned["WidowxReach-Fixed-v0"]
        assert tuned["reward"] == "dense"
        assert min(abs(tuned["learning_rate"] - r) for r in dense_rates) < 1e-12


def test_surplus_trials_are_not_run(tmp_path):
    """Two machines asking for a study's last place at once: the later-numbered trial is
    failed as surplus (no shared lock across machines; the database numbers trials in order)."""
    from types import SimpleNamespace

    from train.tune import _within_budget

    study = optuna.create_study(storage=f"sqlite:///{tmp_path / 's.db'}")
    study.tell(study.ask(), 1.0)
    first, second = study.ask(), study.ask()  # both saw one place left (--trials 2)
    budget = SimpleNamespace(trials=2)
    assert _within_budget(study, budget, [second]) == []
    assert _within_budget(study, budget, [first]) == [first]
    states = {t.number: (t.state, t.user_attrs) for t in study.get_trials()}
    assert states[2] == (optuna.trial.TrialState.FAIL, {"surplus": True})
    assert states[1] == (optuna.trial.TrialState.RUNNING, {})


KILL_SPACE = "learning_rate: {low: 1.0e-4, high: 1.0e-3, log: true}\n"


def _kill_command(storage: str, space: Path, workers: int) -> list[str]:
    # --startup-trials 10: no pruning, so every trial that runs to its end is complete
    return _tune(storage, space, "killed", 3000, 500, "--workers", str(workers), "--heartbeat", "1",
                 "--startup-trials", "10")  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("database", ["sqlite", "postgresql"])
def test_a_worker_killed_mid_trial_costs_one_retried_trial(database, request, tmp_path):
    """Three workers (SQLite: one command's --workers 3; PostgreSQL: three commands, as on
    three machines), one SIGKILLed mid-trial: the living ones fail its trial once its
    heartbeat is stale and run it again with the same values; --trials is reached exactly,
    nothing is left running or waiting, and the living commands exit 0."""
    from optuna.storages import RetryHeartbeatStaleTrialCallback
    from optuna.trial import TrialState

    space = tmp_path / "space.yaml"
    space.write_text(KILL_SPACE)
    if database == "sqlite":
        storage, commands, workers = f"sqlite:///{tmp_path / 'killed.db'}", 1, 3
    else:
        storage, commands, workers = request.getfixturevalue("postgres_url"), 3, 1
    # one storage for this process's polling: a storage per poll opens an engine each, whose
    # pooled connection stays open until garbage collection, and over a slow start (a fresh
    # compilation cache) the polls used up the server's 100 connections
    db = optuna.storages.RDBStorage(storage)
    optuna.create_study(study_name="killed", storage=db, direction="maximize")
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONUNBUFFERED": "1"}
    procs = []
    try:
        for k in range(commands):
            cwd = tmp_path / f"machine_{k}"
            cwd.mkdir()
            procs.append(
                subprocess.Popen(
                    _kill_command(storage, space, workers),
                    cwd=cwd,
                    env=env,
                    stdout=subprocess.PIPE,
                    stderr=subprocess.STDOUT,
                    text=True,
                )
            )
        deadline = time.monotonic() + TIMEOUT_S
        victim = None
        while victim is None:
            assert time.monotonic() < deadline, "no trial started"
            assert all(p.poll() is None for p in procs), [p.poll() for p in procs]
            study = optuna.load_study(study_name="killed", storage=db)
            for trial in study.get_trials(states=(TrialState.RUNNING,)):
                if "worker" in trial.user_attrs and trial.params:  # training with its values
                    os.kill(int(trial.user_attrs["worker"].rsplit(" ", 1)[1]), signal.SIGKILL)
                    victim = trial
                    break
            time.sleep(0.2)
        outputs = [p.communicate(timeout=TIMEOUT_S)[0] for p in procs]
    finally:
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                p.kill()
    killed_pid = int(victim.user_attrs["worker"].rsplit(" ", 1)[1])
    for p, out in zip(procs, outputs, strict=True):
        assert p.returncode == (-signal.SIGKILL if p.pid == killed_pid else 0), out[-3000:]
    if database == "sqlite":
        assert "was killed; its trial was run again" in outputs[0]

    trials = optuna.load_study(study_name="killed", storage=db).get_trials()
    trials = [t for t in trials if not t.user_attrs.get("surplus")]  # see the test above
    by_state = {s: [t.number for t in trials if t.state == s] for s in TrialState}
    assert len(by_state[TrialState.COMPLETE]) == 4, by_state  # --trials, exactly
    assert by_state[TrialState.FAIL] == [victim.number], by_state  # only the killed one
    assert not by_state[TrialState.RUNNING] and not by_state[TrialState.WAITING], by_state
    retried = RetryHeartbeatStaleTrialCallback.retried_trial_number
    retries = [t for t in trials if retried(t) == victim.number]
    assert len(retries) == 1 and retries[0].state == TrialState.COMPLETE
    assert retries[0].params == victim.params  # the values it was killed training with
