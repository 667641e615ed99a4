"""The robot-PC install (``robot/``): only NumPy, dynamixel-sdk and pyserial, and it runs."""

from __future__ import annotations

import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_robot_distribution_declares_only_the_robot_dependencies():
    project = tomllib.loads((ROOT / "robot" / "pyproject.toml").read_text())["project"]
    names = {d.split(">")[0].split("<")[0].split("=")[0].strip() for d in project["dependencies"]}
    assert names == {"numpy", "dynamixel-sdk"}  # pyserial comes with dynamixel-sdk
    assert project["scripts"] == {"mjx-reach-robot": "hardware.cli:main"}
    main = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert "robot" not in main.get("optional-dependencies", {})  # no extra that pulls JAX


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_robot_check_builds_a_fresh_venv_and_runs_against_the_emulator():
    """``robot/check.sh --worktree`` (``make robot-check`` does the same from a clean clone of
    HEAD): a fresh venv holds exactly dynamixel-sdk, mjx-reach-robot, numpy, pyserial and
    ``mjx-reach-robot run`` finishes an episode there. Needs PyPI (or a pip mirror)."""
    out = subprocess.run(
        ["bash", "robot/check.sh", "--worktree"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert "installed besides pip/setuptools: dynamixel-sdk mjx-reach-robot numpy pyserial" in (
        out.stdout
    )
    assert "robot-check: ok" in out.stdout
