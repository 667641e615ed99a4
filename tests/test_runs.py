"""A run directory holds one run: reuse, overwrite, failed starts, copies, resume with --set,
finished runs, STEPS rounding and Ctrl-C never leave a mixed or half-made directory."""

from __future__ import annotations

import csv
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from tiny import CHUNK, TINY

from hardware.policy import load_policy
from train import cli, loop, runner
from train.cli import main

ROOT = Path(__file__).resolve().parents[1]


def _train(runs_dir, name, steps=2 * CHUNK, *extra) -> int:
    argv = ["train", "--run", name, "--runs-dir", str(runs_dir), "--steps", str(steps), "--quiet"]
    for item in TINY:
        argv += ["--set", item]
    return main(argv + list(extra))


def _resume(runs_dir, name, *extra) -> int:
    return main(
        ["train", "--resume", "--run", name, "--runs-dir", str(runs_dir), "--quiet", *extra]
    )


def _steps(run_dir) -> list[int]:
    with open(Path(run_dir) / "seed_0" / "curve.csv", newline="") as f:
        return [int(float(r["env_steps"])) for r in csv.DictReader(f)]


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """One finished two-chunk run; tests copy it rather than train again."""
    runs = tmp_path_factory.mktemp("runs")
    assert _train(runs, "base") == 0
    return runs / "base"


def _copy(finished, tmp_path, name="run") -> Path:
    target = tmp_path / name
    shutil.copytree(finished, target)
    return target


def test_existing_name_is_refused_and_overwrite_starts_clean(finished, tmp_path, capsys):
    run_dir = _copy(finished, tmp_path)
    (run_dir / "eval").mkdir()  # an output of the old run
    before = (run_dir / "summary.json").read_text()
    assert _train(tmp_path, "run") == 2
    err = capsys.readouterr().err
    assert "already exists" in err and "--resume" in err and "--overwrite" in err
    assert (run_dir / "summary.json").read_text() == before and _steps(run_dir) == [256, 512]

    assert _train(tmp_path, "run", 3 * CHUNK, "--overwrite") == 0
    assert f"--overwrite: deleting the run in {run_dir} (" in capsys.readouterr().out
    assert _steps(run_dir) == [256, 512, 768]  # the new run's rows only
    assert not (run_dir / "eval").exists()


def test_failed_start_removes_what_it_created(tmp_path, monkeypatch, capsys):
    """A bug (any exception but the project's input errors) is no bad input: exit 70, one
    line naming the saved traceback, and the half-made run is gone."""

    def broken(*args, **kwargs):
        raise ValueError("the trainer could not start")

    monkeypatch.setattr(loop, "train", broken)
    assert _train(tmp_path, "broken") == cli.EXIT_INTERNAL
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "internal error (ValueError: the trainer could not start)" in err[0]
    saved = Path(err[0].rsplit("the traceback is in ", 1)[1])
    assert "raise ValueError" in saved.read_text() and "Traceback" in saved.read_text()
    saved.unlink()
    assert not (tmp_path / "broken").exists()


def test_resume_of_a_copy_writes_to_the_copy(finished, tmp_path):
    copy = _copy(finished, tmp_path, "copy")
    original = _steps(finished)
    assert _resume(tmp_path, "copy", "--steps", str(4 * CHUNK)) == 0
    assert _steps(copy) == [256, 512, 768, 1024]
    assert _steps(finished) == original  # the run named in the copy's config.yaml is untouched
    saved = yaml.safe_load((copy / "config.yaml").read_text())
    assert saved["run"]["runs_dir"] == str(tmp_path) and saved["run"]["total_steps"] == 1024
    summary = yaml.safe_load((copy / "summary.json").read_text())
    assert summary["total_steps_per_seed"] == 1024


def test_resume_set_applies_resumable_keys_and_refuses_others(finished, tmp_path, capsys):
    _copy(finished, tmp_path)
    assert _resume(tmp_path, "run", "--set", "num_envs=8") == 2
    assert "num_envs cannot change when resuming" in capsys.readouterr().err
    assert _resume(tmp_path, "run", "--set", "learning_rat=0.01") == 2
    assert "did you mean 'learning_rate'" in capsys.readouterr().err
    assert _resume(tmp_path, "run", "--set", "learning_rate=0.002", "--steps", "768") == 0
    saved = yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())
    assert saved["algo"]["learning_rate"] == pytest.approx(0.002)
    assert saved["changes"][-1]["set"] == {"learning_rate": 0.002, "total_steps": 768}


def test_finished_run_says_so_and_resume_flags_for_a_new_run_are_refused(
    finished, tmp_path, capsys
):
    run_dir = _copy(finished, tmp_path)
    before = (run_dir / "summary.json").read_text()
    assert _resume(tmp_path, "run") == 0
    assert "finished at 512 env steps" in capsys.readouterr().out
    assert (run_dir / "summary.json").read_text() == before
    assert _resume(tmp_path, "run", "--num-envs", "8") == 2
    assert "drop --num-envs 8 (saved: 16)" in capsys.readouterr().err
    assert _resume(tmp_path, "run", "--algo", "ppo", "--num-envs", "16") == 0  # the saved values


def test_non_finite_training_ends_in_one_line_with_the_policy_exported(finished, tmp_path, capsys):
    run_dir = _copy(finished, tmp_path)
    assert _resume(tmp_path, "run", "--set", "reward_scale=.nan") == 2  # refused when read
    assert "reward_scale" in capsys.readouterr().err
    (run_dir / "seed_0" / "policy.npz").unlink()
    # a learning rate that sends the weights to inf/NaN in the next chunk
    assert _resume(tmp_path, "run", "--set", "learning_rate=1e30", "--steps", "1024") == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not finite at env step 768" in err[0]
    assert "checkpoint at env step 512 kept" in err[0] and "--resume --run run" in err[0]
    load_policy(run_dir / "seed_0" / "policy.npz")
    assert _steps(run_dir) == [256, 512]


def test_resume_without_an_intact_checkpoint_is_refused(finished, tmp_path, capsys):
    run_dir = _copy(finished, tmp_path)
    shutil.rmtree(run_dir / "checkpoints")
    assert _resume(tmp_path, "run", "--steps", str(4 * CHUNK)) == 2
    assert "no intact checkpoint to resume from" in capsys.readouterr().err
    assert _steps(run_dir) == [256, 512]  # nothing appended to the old curve


def test_empty_or_missing_config_is_a_clear_error(finished, tmp_path, capsys):
    run_dir = _copy(finished, tmp_path)
    (run_dir / "config.yaml").write_text("")
    assert _resume(tmp_path, "run") == 2
    assert "is empty or not a run config" in capsys.readouterr().err
    assert _resume(tmp_path, "nowhere") == 2
    assert "no config.yaml" in capsys.readouterr().err


def test_steps_rounding_is_printed_and_recorded(tmp_path, capsys):
    assert _train(tmp_path, "odd", 300) == 0
    out = capsys.readouterr().out
    assert "300 steps per seed become 512" in out
    summary = yaml.safe_load((tmp_path / "odd" / "summary.json").read_text())
    assert summary["total_steps_per_seed"] == 512 and summary["steps_requested"] == 300


@pytest.mark.slow
def test_ctrl_c_keeps_checkpoint_exports_policy_and_resumes(tmp_path):
    """SIGINT to a training process: exit 130, one line naming the resume command, the last
    checkpoint and its policy kept; resuming from it finishes the run."""
    run_dir = tmp_path / "long"
    cmd = [
        sys.executable,
        "-m",
        "train.cli",
        "train",
        "--run",
        "long",
        "--runs-dir",
        str(tmp_path),
        "--steps",
        str(10_000 * CHUNK),
        "--quiet",
        "--set",
        "checkpoint_interval_s=0",  # the first chunk's checkpoint: no wait for the interval
    ]
    for item in TINY:
        cmd += ["--set", item]
    env = {**os.environ, "JAX_COMPILATION_CACHE_DIR": str(ROOT / ".jax_cache")}
    proc = subprocess.Popen(
        cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + 600
    while not runner.has_checkpoint(run_dir) and proc.poll() is None:
        assert time.monotonic() < deadline, "no checkpoint within 10 minutes"
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == cli.EXIT_INTERRUPTED, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert "interrupted at env step" in last
    printed = shlex.split(last.split("resume: ", 1)[1])  # runnable from where it was started
    assert Path(ROOT, printed[0]) == Path(sys.executable)  # python -m train.cli started it
    assert printed[1:] == ["-m", "train.cli", "train", "--resume", "--run", "long"] + [
        "--runs-dir",
        str(tmp_path),
    ]
    load_policy(run_dir / "seed_0" / "policy.npz")
    done = max(int(p.name) for p in (run_dir / "checkpoints").iterdir() if p.name.isdigit())
    assert _steps(run_dir)[-1] == done * CHUNK  # the curve ends where the checkpoint is
    extend = ["--steps", str((done + 1) * CHUNK), "--quiet"]  # the printed command, as printed
    subprocess.run(printed + extend, cwd=ROOT, env=env, check=True, timeout=600)
    assert _steps(run_dir)[-1] == (done + 1) * CHUNK
    assert (run_dir / "summary.json").is_file()


@pytest.mark.slow
def test_checkpoints_wait_for_their_interval_but_the_end_is_always_saved(tmp_path):
    def saved(name):
        return sorted(int(p.name) for p in (tmp_path / name / "checkpoints").iterdir())

    assert _train(tmp_path, "sparse", 3 * CHUNK, "--set", "checkpoint_interval_s=1e6") == 0
    assert saved("sparse") == [3]
    assert _train(tmp_path, "dense", 3 * CHUNK, "--set", "checkpoint_interval_s=0") == 0
    assert saved("dense") == [2, 3]  # a save every chunk; Orbax keeps the last two
    every_third = ["--set", "checkpoint_every=3", "--set", "checkpoint_interval_s=0"]
    assert _train(tmp_path, "third", 5 * CHUNK, *every_third) == 0
    assert saved("third") == [3, 5]


@pytest.mark.slow
def test_tune_trial_scores_what_training_and_eval_print(tmp_path, monkeypatch):
    """One config tuned (a one-value search space) and trained: the trial's value, the run's
    summary and ``mjx-reach eval`` of its policy file (which always scores the study's −d²)
    give one return, although the agent trains on −d."""
    import json

    import optuna

    from eval.evaluate import evaluate_run, load_run

    monkeypatch.chdir(tmp_path)
    (tmp_path / "space.yaml").write_text("learning_rate: {choices: [0.0005]}\n")
    fixed = [*TINY, "reward=distance"]
    argv = [
        "tune",
        "--algo",
        "ppo",
        "--trials",
        "1",
        "--steps",
        str(2 * CHUNK),
        "--search",
        "space.yaml",
        "--eval-episodes",
        "4",
        "--storage",
        "sqlite:///s.db",
        "--study",
        "s",
    ]
    assert main(argv + [a for item in fixed for a in ("--set", item)]) == 0
    trial = optuna.load_study(study_name="s", storage="sqlite:///s.db").trials[0]
    assert (
        _train(
            tmp_path, "run", 2 * CHUNK, "--set", "learning_rate=0.0005", "--set", "reward=distance"
        )
        == 0
    )
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    evaluated = evaluate_run(load_run(tmp_path / "run"), "mjx", 4, random=False).per_seed[0]
    assert trial.user_attrs["return"] == pytest.approx(summary["eval_mean"]["return"], rel=1e-5)
    assert evaluated["return"] == pytest.approx(summary["eval_mean"]["return"], rel=1e-4)


def test_sb3_summary_is_what_eval_prints_on_its_backend(tmp_path, capsys):
    """SB3 shares the runner's evaluation: the summary's return is ``mjx-reach eval
    --backend mujoco`` of the exported policy file; SB3's whole-rollout rounding of STEPS is
    printed first and the steps it ran recorded."""
    import json

    from eval.evaluate import evaluate_run, load_run

    argv = [
        "train",
        "--algo",
        "sb3_ppo",
        "--run",
        "s",
        "--runs-dir",
        str(tmp_path),
        "--steps",
        "300",
        "--quiet",
        "--set",
        "n_steps=16",
        "--set",
        "batch_size=32",
        "--set",
        "log_every=128",
        "--set",
        "eval_episodes=3",
    ]
    assert main(argv) == 0
    assert "300 steps per seed become 384" in capsys.readouterr().out  # 8 envs x 16 steps
    summary = json.loads((tmp_path / "s" / "summary.json").read_text())
    assert summary["total_steps_per_seed"] == 384 and summary["steps_requested"] == 300
    result = evaluate_run(load_run(tmp_path / "s"), "mujoco", 3, random=False)
    assert result.per_seed[0]["return"] == pytest.approx(summary["eval_mean"]["return"], rel=1e-4)
    assert summary["eval_mean"]["episodes"] == 3
