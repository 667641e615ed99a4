"""Optuna tuning: a tiny study shared by two worker processes finishes, prunes, resumes and
writes a hyperparameter YAML that ``mjx-reach train`` accepts."""

from __future__ import annotations

import sqlite3
import time

import optuna
import pytest
import yaml

from train.cli import main

# A sparse-reward trial returns about -100 per episode against about -3 for a dense one, so the
# median pruner must stop it at its first chunk with episodes once a dense trial has finished
# (2 envs: episodes end every 200 env steps).
SPACE = """
learning_rate: {low: 1.0e-4, high: 1.0e-3, log: true}
reward: {choices: [dense, sparse]}
"""


def _tune(tmp_path, trials, *extra):
    args = [
        "tune",
        "--algo",
        "sb3_a2c",
        "--trials",
        str(trials),
        "--steps",
        "400",
        "--search",
        str(tmp_path / "space.yaml"),
        "--set",
        "log_every=100",
        "--set",
        "num_envs=2",
        "--storage",
        f"sqlite:///{tmp_path / 'study.db'}",
        "--study",
        "tiny",
        "--eval-episodes",
        "2",
        "--startup-trials",
        "1",
        "--warmup-chunks",
        "0",
        *extra,
    ]
    assert main(args) == 0


def _states(tmp_path):
    study = optuna.load_study(study_name="tiny", storage=f"sqlite:///{tmp_path / 'study.db'}")
    return [t.state for t in study.get_trials()]


@pytest.mark.slow
def test_tiny_study_two_workers_prunes_resumes_writes_yaml(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "space.yaml").write_text(SPACE)
    _tune(tmp_path, 2, "--workers", "2", "--enqueue", "reward=dense", "--enqueue", "reward=dense")
    states = _states(tmp_path)
    assert len(states) == 2 and optuna.trial.TrialState.COMPLETE in states

    _tune(tmp_path, 3, "--enqueue", "reward=sparse")  # resumes the study: one more trial
    states = _states(tmp_path)
    assert len(states) == 3
    assert states[2] == optuna.trial.TrialState.PRUNED

    out = capsys.readouterr().out
    assert "trial 2: pruned  learning_rate=" in out  # one line per trial (this process's)
    best = tmp_path / "runs" / "tune" / "tiny" / "best.yaml"
    assert f"best hyperparameters: {best.relative_to(tmp_path)}" in out
    header = best.read_text()
    for line in ("# study: tiny", "# trials: 3", "# best_value: ", "# date: ", "# device: cpu"):
        assert line in header  # the provenance issue 16's study reads
    tuned = yaml.safe_load(header)["WidowxReach-Fixed-v0"]
    assert tuned["reward"] == "dense" and tuned["obs"] == "paper"
    assert (
        main(
            [
                "train",
                "--algo",
                "sb3_a2c",
                "--hparams",
                str(best),
                "--steps",
                "80",
                "--run",
                "t",
                "--quiet",
                "--set",
                "eval_episodes=1",
            ]
        )
        == 0
    )
    saved = yaml.safe_load((tmp_path / "runs" / "t" / "config.yaml").read_text())
    assert saved["algo"]["learning_rate"] == pytest.approx(tuned["learning_rate"])


@pytest.mark.slow
def test_jax_trials_train_batched(tmp_path, monkeypatch):
    """Two JAX PPO trials train in one compiled program (vmapped dynamic fields)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "space.yaml").write_text("learning_rate: {low: 1.0e-4, high: 1.0e-2, log: true}\n")
    args = [
        "tune",
        "--algo",
        "ppo",
        "--trials",
        "2",
        "--batch",
        "2",
        "--steps",
        "512",
        "--search",
        str(tmp_path / "space.yaml"),
        "--eval-episodes",
        "4",
        "--set",
        "num_envs=8",
        "--set",
        "rollout_len=16",
        "--set",
        "updates_per_chunk=2",
        "--set",
        "minibatches=2",
        "--set",
        "epochs=1",
    ]
    assert main(args) == 0
    study = optuna.load_study(
        study_name="ppo_fixed_paper", storage="sqlite:///runs/tune/ppo_fixed_paper.db"
    )
    trials = study.get_trials()
    assert len(trials) == 2
    assert trials[0].params["learning_rate"] != trials[1].params["learning_rate"]
    assert all(t.state == optuna.trial.TrialState.COMPLETE for t in trials)
    assert all(t.user_attrs["episodes"] == 4 for t in trials)


def _tuning(tmp_path, heartbeat=1):
    from train.tune import Tuning

    storage = f"sqlite:///{tmp_path / 'beats.db'}"
    return Tuning("sb3_a2c", "WidowxReach-Fixed-v0", "paper", "beats", storage, 3, 1, False,
                  {}, [], 1, 0, 0, heartbeat=heartbeat)  # fmt: skip


def test_fail_stale_fails_only_trials_whose_worker_is_gone(tmp_path):
    """A live worker's trial (heartbeat recorded) is never failed, also with --fail-stale; a
    trial whose heartbeats stopped is failed and queued again with its values; a trial of a
    session without heartbeats only with --fail-stale (``silent``)."""
    from optuna.distributions import FloatDistribution
    from optuna.storages import RetryHeartbeatStaleTrialCallback
    from optuna.trial import TrialState

    from train.tune import GRACE, fail_stale, heartbeats

    tuning = _tuning(tmp_path)
    study = optuna.create_study(study_name="beats", storage=tuning.rdb())
    space = {"x": FloatDistribution(0, 1)}
    live, dead, silent = study.ask(space), study.ask(space), study.ask(space)
    with heartbeats(study, [live], tuning.heartbeat):
        with heartbeats(study, [dead], tuning.heartbeat):
            pass  # one heartbeat, then its worker is gone
        time.sleep(GRACE * tuning.heartbeat + 2)
        assert fail_stale(study, tuning.heartbeat) == [dead.number]
        assert fail_stale(study, tuning.heartbeat, silent=True) == [silent.number]
        study.tell(live, 1.0)  # the live worker finishes as usual
    trials = {t.number: t for t in study.get_trials()}
    assert trials[live.number].state == TrialState.COMPLETE
    assert trials[dead.number].state == trials[silent.number].state == TrialState.FAIL
    retries = [t for t in trials.values() if t.state == TrialState.WAITING]
    retried = {RetryHeartbeatStaleTrialCallback.retried_trial_number(t): t for t in retries}
    assert sorted(retried) == [dead.number, silent.number]
    for number, retry in retried.items():
        assert retry.params == trials[number].params


def test_read_only_or_locked_storage_is_refused_in_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "space.yaml").write_text(SPACE)
    db = tmp_path / "study.db"
    optuna.create_study(study_name="tiny", storage=f"sqlite:///{db}")
    before = db.read_bytes()
    args = ["tune", "--algo", "sb3_a2c", "--trials", "1", "--study", "tiny"]
    args += ["--search", str(tmp_path / "space.yaml")]
    for storage, reason in (
        (f"sqlite:///file:{db}?mode=ro&uri=true", "readonly database"),
        (f"sqlite:///{db}", "database is locked"),
    ):
        lock = sqlite3.connect(db)
        if reason == "database is locked":
            lock.execute("BEGIN EXCLUSIVE")  # another program writing the database
        try:
            assert main([*args, "--storage", storage]) == 2
        finally:
            lock.close()
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "cannot open the study database for writing" in err[0], err
        assert reason in err[0] and "Traceback" not in err[0]
    assert db.read_bytes() == before
