"""``train.tune``'s sampling loop, without training: rounds of at most ``--batch`` trials that
TPE samples after the previous round finished, the median pruner from the second round on, the
objective with nothing added, ``same_as`` entries and the study's ETA line."""

from __future__ import annotations

import optuna
import pytest

from train import tune
from train.config import ConfigError


def _tuning(tmp_path, trials=6, batch=3):
    storage = f"sqlite:///{tmp_path / 'rounds.db'}"
    optuna.create_study(study_name="r", storage=storage, direction="maximize")
    space = {"lr": {"low": 1e-5, "high": 1.0, "log": True}, "critic_lr": {"same_as": "lr"}}
    return tune.Tuning(
        "ppo",
        "WidowxReach-Fixed-v0",
        "paper",
        "r",
        storage,
        trials,
        batch,
        False,
        space,
        [],
        startup_trials=batch,
        warmup_chunks=0,
        seed=0,
    )


def test_rounds_see_finished_results_and_prune_from_round_two(tmp_path, monkeypatch, capsys):
    tuning = _tuning(tmp_path)
    rounds = []

    def fake_round(study, tuning_, trials, episodes):
        finished = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
        rounds.append(([t.number for t in trials], len(finished)))
        for trial in trials:
            values = tune.suggest(trial, tuning_.space)
            assert values["critic_lr"] == values["lr"]
            score = -100.0 - trial.number  # later trials do worse: the median prunes them
            pruned = any(tune._report(tuning_, trial, k, score) for k in (1, 2, 3))
            metrics = {"return": score, "success_20mm": 0.5, "success_5mm": 0.0}
            tune._finish(study, tuning_, trial, None if pruned else metrics, pruned)

    monkeypatch.setattr(tune, "jax_trials", fake_round)
    tune.worker(tuning, eval_episodes=4)
    assert rounds == [([0, 1, 2], 0), ([3, 4, 5], 3)]
    study = tuning.open()
    states = [t.state for t in study.get_trials()]
    assert states[:3] == [optuna.trial.TrialState.COMPLETE] * 3
    assert states[3:] == [optuna.trial.TrialState.PRUNED] * 3
    assert study.best_value == -100.0  # the return itself: no SR term added
    assert "ETA: 3 trials left" in capsys.readouterr().out


def test_report_points_spread_over_the_trial():
    assert tune.report_chunks(5, 5) == {1, 2, 3, 4}
    assert tune.report_chunks(11, 5) == {2, 4, 6, 8, 10}
    assert tune.report_chunks(1, 5) == set() and tune.report_chunks(8, 0) == set()


def test_rounds_larger_than_ten_are_refused(tmp_path):
    from train.cli import main

    with pytest.raises(ConfigError, match="at most 10 trials per round"):
        tune.tune(batch=50)
    assert main(["tune", "--batch", "11"]) != 0
