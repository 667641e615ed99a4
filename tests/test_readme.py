"""The README's examples run as written: its Python blocks execute, every ``make`` line is a
well-formed target whose variables reach the command, commands use only what earlier lines
made, and the first commands run in order in a fresh copy of the tree and leave ``git status``
clean."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README, flags=re.S)


def command_lines() -> list[str]:
    """The indented (4-space) code lines, in order, comments cut."""
    lines, previous_blank = [], True
    for line in README.splitlines():
        if line.startswith("    ") and (previous_blank or lines and lines[-1][1]):
            lines.append((line[4:].split("  #")[0].strip(), True))
        elif line.strip():
            lines.append(("", False))
        previous_blank = not line.strip()
    return [text for text, code in lines if code and text]


def test_python_blocks_run():
    assert python_blocks(), "the README lost its Python example"
    for block in python_blocks():
        exec(compile(block, "README.md", "exec"), {})


def _fake_venv(tmp_path) -> Path:
    venv = tmp_path / "venv"
    (venv / "bin").mkdir(parents=True)
    (venv / ".installed").touch()
    return venv


def test_make_lines_name_real_targets_and_pass_their_variables(tmp_path):
    """``make -n`` of each line (nothing runs): the target exists and every ``VAR=value``
    given shows in the command it would run."""
    makes = [c for c in command_lines() if c.startswith("make ")]
    assert {"make train", "make test", "make eval", "make report"} <= set(makes)
    venv = _fake_venv(tmp_path)
    for line in makes:
        words = shlex.split(line)[1:]
        cmd = ["make", "-n", "--no-print-directory", "-C", str(ROOT), f"VENV={venv}"]
        done = subprocess.run(
            [*cmd, "-o", str(venv / ".installed"), *words],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert done.returncode == 0, (line, done.stderr)
        for word in words:
            if "=" in word:
                value = word.split("=", 1)[1]
                assert value in done.stdout, (line, value, done.stdout)


def test_commands_use_only_programs_earlier_lines_made():
    """A command's program is make, python3, a path an earlier line created (robot-venv/bin/
    after ``python3 -m venv robot-venv``) or ``.venv/bin/`` (made by every make target)."""
    made = [".venv/bin/"]
    for line in command_lines():
        program = shlex.split(line)[0]
        if program in ("make", "python3"):
            made += [f"{m}/bin/" for m in re.findall(r"-m venv (\S+)", line)]
            continue
        assert any(program.startswith(m) for m in made), f"{line!r}: {program} is not made yet"


def _fresh_copy(tmp_path) -> Path:
    """The tree as a fresh clone has it (tracked and new, not ignored), committed."""
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        check=True,
    ).stdout.split(b"\0")
    clone = tmp_path / "clone"
    for name in filter(None, (n.decode() for n in listed)):
        if (ROOT / name).is_file():
            (clone / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, clone / name)
    git = ["git", "-c", "user.email=t@t", "-c", "user.name=t"]
    subprocess.run([*git, "init", "-q"], cwd=clone, check=True)
    subprocess.run([*git, "add", "-A"], cwd=clone, check=True)
    subprocess.run([*git, "commit", "-qm", "clone"], cwd=clone, check=True)
    return clone


FIRST = [
    # The README's first commands in its order, each at the smallest scale that still runs
    # it end to end (one training chunk, 8 evaluation episodes).
    ["train", "STEPS=1", "ARGS=--set eval_episodes=8"],
    ["eval", "ARGS=--episodes 8"],
    ["report", "ARGS=--episodes 8 --no-transfer"],
]


@pytest.mark.slow
def test_first_commands_run_in_order_in_a_fresh_copy_and_leave_git_clean(tmp_path):
    assert [f"make {c[0]}" for c in FIRST] == [
        c for c in command_lines() if c in ("make train", "make eval", "make report")
    ][:3]
    clone = _fresh_copy(tmp_path)
    venv = Path(sys.executable).parent.parent  # the venv running the tests: no second setup
    cache = os.environ.get("JAX_COMPILATION_CACHE_DIR", str(ROOT / ".jax_cache"))
    env = {**os.environ, "PYTHONPATH": str(clone), "JAX_COMPILATION_CACHE_DIR": cache}
    for words in FIRST:
        cmd = ["make", "--no-print-directory", f"VENV={venv}", "-o", f"{venv}/.installed"]
        done = subprocess.run(
            [*cmd, *words], cwd=clone, env=env, capture_output=True, text=True, timeout=900
        )
        assert done.returncode == 0, (words, done.stdout[-2000:], done.stderr[-3000:])
    assert (clone / "runs" / "latest" / "seed_0" / "policy.npz").is_file()
    assert (clone / "runs" / "latest" / "eval" / "mjx.md").is_file()
    assert (clone / "runs" / "report" / "results.md").is_file()
    status = subprocess.run(
        ["git", "status", "--porcelain"], cwd=clone, capture_output=True, text=True, check=True
    )
    assert status.stdout == ""
