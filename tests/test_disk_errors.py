"""A full disk at any writer of a run (checkpoint, curve.csv, TensorBoard, policy export,
summary) ends in one ``error:`` line naming the path and the free space, exit 74, with the last
good checkpoint intact: the resume afterwards finishes the run with every curve row once."""

from __future__ import annotations

import csv
import errno
import json
import shutil
from pathlib import Path

import orbax.checkpoint as ocp
import pytest
import tensorboardX
from tiny import CHUNK, TINY

from train import cli, runner
from train.cli import main

TINY = [*TINY, "checkpoint_interval_s=0"]


def _full(*_args, **_kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")  # as a write reports it: no path


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished run of two chunks (checkpoints 1 and 2) that each test copies and extends."""
    runs = tmp_path_factory.mktemp("runs")
    argv = ["train", "--run", "base", "--runs-dir", str(runs), "--steps", str(2 * CHUNK)]
    assert main([*argv, "--quiet", *[a for item in TINY for a in ("--set", item)]]) == 0
    return runs / "base"


def _resume(runs_dir: Path, steps: int) -> int:
    argv = ["train", "--resume", "--run", "run", "--runs-dir", str(runs_dir), "--quiet"]
    return main([*argv, "--steps", str(steps)])


def _steps(run_dir: Path) -> list[int]:
    with open(run_dir / "seed_0" / "curve.csv", newline="") as f:
        return [int(float(r["env_steps"])) for r in csv.DictReader(f)]


def _partial_checkpoint(self, step, *args, **kwargs):
    """Orbax starting step ``step``'s files, then the disk filling up."""
    (Path(self.directory) / f"{step}.orbax-checkpoint-tmp-1").mkdir()
    (Path(self.directory) / f"{step}.orbax-checkpoint-tmp-1" / "part").write_bytes(b"x" * 100)
    _full()


class _FullCsv(csv.DictWriter):
    def writerow(self, row):
        if isinstance(row.get("env_steps"), int | float):  # a data row, not the header
            _full()
        return super().writerow(row)


def _full_summary(original):
    def write_text(self, *args, **kwargs):
        if self.name == ".summary.json.tmp":
            self.write_bytes(b'{"eval_me')  # half a file, then the disk is full
            _full()
        return original(self, *args, **kwargs)

    return write_text


# (what fails, how to make it fail, the path the line must name, the checkpoint kept)
WRITERS = [
    ("checkpoint", lambda mp: mp.setattr(ocp.CheckpointManager, "save", _partial_checkpoint),
     "checkpoints/3", 2),
    ("curve.csv", lambda mp: mp.setattr(csv, "DictWriter", _FullCsv), "seed_0/curve.csv", 2),
    ("tensorboard", lambda mp: mp.setattr(tensorboardX.SummaryWriter, "flush", _full),
     "seed_0/tb", 2),
    ("export", lambda mp: mp.setattr(runner, "export_policy", _full), "seed_0/policy.npz", 3),
    ("summary", lambda mp: mp.setattr(Path, "write_text", _full_summary(Path.write_text)),
     "summary.json", 3),
]  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize(("what", "fail", "path", "kept"), WRITERS, ids=[w[0] for w in WRITERS])
def test_a_full_disk_ends_in_one_line_and_the_run_resumes(
    finished, tmp_path, monkeypatch, capsys, what, fail, path, kept
):
    run_dir = tmp_path / "run"
    shutil.copytree(finished, run_dir)
    summary_before = (run_dir / "summary.json").read_text()
    with monkeypatch.context() as mp:
        fail(mp)
        assert _resume(tmp_path, 3 * CHUNK) == cli.EXIT_IO
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    line = err[0]
    assert line.startswith("mjx-reach train: error: ") and "Traceback" not in line
    assert f"{run_dir / path}: No space left on device [ENOSPC]" in line
    assert "free on its filesystem" in line
    assert f"checkpoint {kept} is intact" in line and " train --resume --run run" in line
    digits = sorted(int(p.name) for p in (run_dir / "checkpoints").iterdir() if p.name.isdigit())
    assert digits[-1] == kept and not list((run_dir / "checkpoints").glob("*tmp*"))
    assert (run_dir / "summary.json").read_text() == summary_before  # whole, if stale

    assert _resume(tmp_path, 3 * CHUNK) == 0
    assert _steps(run_dir) == [CHUNK, 2 * CHUNK, 3 * CHUNK]
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["total_steps_per_seed"] == 3 * CHUNK
    assert (run_dir / "seed_0" / "policy.npz").is_file()
