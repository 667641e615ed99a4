"""What a newcomer meets first: printed commands that run as printed, ``runs/latest`` for the
make targets, a missing extra named with its install line, render's fixed-goal note, and make
ending quietly after Ctrl-C."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from policies import write_policy

from eval.evaluate import EvalError, gym_env, load_run
from mjx_reach import invocation
from mjx_reach.errors import ConfigError
from train import runner
from train.cli import main
from train.export import env_settings

ROOT = Path(__file__).resolve().parents[1]
ENV1, ENV2 = "WidowxReach-Fixed-v0", "WidowxReach-Random-v0"


def _script(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("#!/bin/sh\nexit 0\n")
    path.chmod(0o755)
    return path


def test_printed_commands_name_the_program_as_it_was_started(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    script = _script(tmp_path / ".venv" / "bin" / "mjx-reach")
    monkeypatch.setattr(sys, "argv", [str(script), "train"])
    monkeypatch.setenv("PATH", "/usr/bin:/bin")
    assert invocation.command("train", "--run", "a b") == ".venv/bin/mjx-reach train --run 'a b'"
    monkeypatch.setenv("PATH", f"{script.parent}:/usr/bin:/bin")  # activated venv, pipx, ...
    assert invocation.program() == "mjx-reach"
    monkeypatch.setattr(sys, "argv", ["-m"])  # python -m train.cli, from outside its venv
    assert invocation.program() == f"{os.path.abspath(sys.executable)} -m train.cli"


def _fake_run(runs: Path, name: str, goal_env: str = ENV1) -> Path:
    rng = np.random.default_rng(0)
    layers = [(rng.normal(size=(9, 8)), np.zeros(8)), (rng.normal(size=(8, 6)), np.zeros(6))]
    goal = {ENV1: "fixed", ENV2: "random"}[goal_env]
    return write_policy(runs / name / "seed_0" / "policy.npz", layers, goal=goal, obs="paper")


def test_latest_points_to_the_run_trained_last(tmp_path):
    runs = tmp_path / "runs"
    with pytest.raises(EvalError, match="no .*latest yet: it points to the newest run"):
        load_run(runs / "latest")
    for name in ("first", "second"):
        _fake_run(runs, name)
        runner.point_latest(runs / name)
        assert os.readlink(runs / "latest") == name  # relative: the runs dir may move
    assert load_run(runs / "latest").policies[0].meta["algorithm"] == "ppo"
    runner.point_latest(runs / "gone")  # a start that failed removed its directory
    assert os.readlink(runs / "latest") == "second"
    (runs / "latest").unlink()
    (runs / "latest").mkdir()  # a real run named latest is left alone
    runner.point_latest(runs / "first")
    assert (runs / "latest").is_dir() and not (runs / "latest").is_symlink()


def test_missing_run_error_prints_a_runnable_train_command(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["-m"])
    with pytest.raises(EvalError) as info:
        load_run(tmp_path / "nope")
    train = f"{invocation.program()} train --run nope --runs-dir {tmp_path}"
    assert f"`{train}`" in str(info.value)


def test_missing_extras_are_named_with_their_install_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # as if not installed
    argv = ["train", "--algo", "sb3_ppo", "--runs-dir", str(tmp_path), "--steps", "64"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "needs the [sb3] extra (stable_baselines3 not installed)" in err
    assert "pip install -e '.[sb3]'" in err and "Traceback" not in err
    assert not any(tmp_path.iterdir())  # refused before anything was made

    monkeypatch.setitem(sys.modules, "pybullet", None)
    with pytest.raises(EvalError, match=r"\[pybullet\] extra: pip install -e '\.\[pybullet\]'"):
        gym_env(env_settings(ENV1, {"obs": "paper"}), "pybullet")
    import gymnasium

    with pytest.raises(ConfigError, match=r"pybullet backend needs the \[pybullet\] extra"):
        gymnasium.make(f"mjx_reach/{ENV1}", backend="pybullet")

    monkeypatch.setitem(sys.modules, "brax", None)
    import mjx_reach
    from mjx_reach.wrappers import brax_env

    with pytest.raises(ConfigError, match=r"the Brax adapter needs the \[brax\] extra"):
        brax_env(mjx_reach.make(ENV1))


@pytest.mark.parametrize(("env", "distinct"), [(ENV1, 1), (ENV2, 4)])
def test_render_says_how_many_distinct_episodes_a_fixed_goal_gives(
    tmp_path, monkeypatch, capsys, env, distinct
):
    from mjx_reach.render import commands

    _fake_run(tmp_path, "r", env)
    rendered = {}

    def fake_render(policy, out, episodes, *args, **kwargs):
        rendered["episodes"] = commands.distinct_episodes(commands.load_policy(policy), episodes)
        return []

    monkeypatch.setattr(commands, "render_policy", fake_render)
    assert main(["render", "--run", "r", "--runs-dir", str(tmp_path), "--episodes", "4"]) == 0
    out = capsys.readouterr().out
    assert rendered["episodes"] == distinct
    note = "is a fixed-goal policy: its 4 deterministic episodes are one episode 4 times"
    assert (note in out) == (env == ENV1) and ("1 distinct episode is rendered" in out) == (
        env == ENV1
    )


def _fake_venv(tmp_path, exit_code: int) -> Path:
    """A .venv whose mjx-reach prints its arguments and exits with ``exit_code``."""
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    tool = venv / "bin" / "mjx-reach"
    tool.write_text(f'#!/bin/sh\necho "mjx-reach $*"\nexit {exit_code}\n')
    tool.chmod(0o755)
    (venv / ".installed").touch()
    os.utime(venv / ".installed", (2**31, 2**31))  # newer than pyproject.toml: no setup
    return venv


def _make(tmp_path, *args, exit_code=0):
    venv = _fake_venv(tmp_path, exit_code)
    cmd = ["make", "--no-print-directory", "-C", str(ROOT), f"VENV={venv}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize(
    ("target", "expected"),
    [
        ("eval", "eval --run latest --backend mjx"),
        ("report", "report --runs latest"),
        ("render", "render --run latest --seed 0 --episodes 4 --backend mujoco"),
    ],
)
def test_make_targets_default_to_the_latest_run(tmp_path, target, expected):
    done = _make(tmp_path, target, "MUJOCO_GL=egl")
    assert done.returncode == 0, done.stderr
    assert f"mjx-reach {expected}" in done.stdout
    named = _make(tmp_path / "named", target, "RUN=mine", "RUNS=mine", "MUJOCO_GL=egl")
    assert "latest" not in named.stdout.splitlines()[-1] and "mine" in named.stdout
    if target != "report":  # a policy file instead of a run: no --run at all
        file = _make(tmp_path / "file", target, "ARGS=--policy p.npz", "MUJOCO_GL=egl")
        assert "--run" not in file.stdout.splitlines()[-1] and "--policy p.npz" in file.stdout


def test_make_ends_quietly_after_ctrl_c_and_reports_other_failures(tmp_path):
    stopped = _make(tmp_path, "train", exit_code=130)  # what mjx-reach returns after Ctrl-C
    assert stopped.returncode == 0 and "Error" not in stopped.stderr
    failed = _make(tmp_path / "other", "train", exit_code=2)
    assert failed.returncode != 0 and "Error" in failed.stderr
