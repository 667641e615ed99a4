"""Training progress: a live line that fits 80 columns on a terminal, plain timed lines in a
log file, the return labelled with the reward it is."""

from __future__ import annotations

import io
import re

import numpy as np
import pytest
from rich.console import Console

from mjx_reach.task import REWARDS
from train.cli import main
from train.logger import REWARD_LABELS, TrainingProgress, clock, fit

METRICS = {
    "return": np.array([-12.345, np.nan]),  # a row with no finished episode is skipped
    "success_50mm": np.array([0.95, 0.95]),
    "success_5mm": np.array([0.12, 0.12]),
}
ANSI = re.compile(r"\x1b\[[0-9;?]*[a-zA-Z]")


class FakeClock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def _chunks(progress, clock_, seconds, steps=100_000, total=2_000_000):
    """Chunks of ``steps`` env steps every ``seconds``, the first after a 60 s compile."""
    clock_.t += 60.0
    done = 0
    while done < total:
        done += steps
        progress.update(done, METRICS, 50_000.0)
        clock_.t += seconds


def test_every_reward_has_a_label():
    assert set(REWARD_LABELS) == set(REWARDS)


@pytest.mark.parametrize("width", [80, 120])
def test_terminal_line_fits_and_keeps_elapsed_and_eta_readable(width):
    buf, clock_ = io.StringIO(), FakeClock()
    console = Console(file=buf, width=width, force_terminal=True)
    progress = TrainingProgress(
        "sac_her random x10", 2_000_000, reward="distance", console=console, clock_fn=clock_
    )
    with progress:
        assert progress.live
        clock_.t += 60.0
        progress.update(1_000_000, METRICS, 123_456.0)
        clock_.t += 62.0
        progress.update(1_100_000, METRICS, 123_456.0)
        line = progress.line(console.width - 1)
    shown = [ANSI.sub("", s).strip() for s in buf.getvalue().replace("\r", "\n").splitlines()]
    assert shown[0].startswith("progress shows the train reward −d (distance, not the study's)")
    assert line in shown  # what the terminal got
    assert len(line) <= width - 1
    assert "ret(−d) -12.345" in line and "SR@50 0.95" in line and "SR@5 0.12" in line
    # 2:02 since the start; 100k steps in 62 s since the first chunk: 900k left take 9:18
    assert line.endswith("2:02 ETA 9:18")
    if width >= 120:
        assert "sac_her random x10" in line and "123.5k/s" in line


def test_log_file_gets_one_plain_line_every_interval_and_the_last():
    buf, clock_ = io.StringIO(), FakeClock()
    console = Console(file=buf, width=80)  # not a terminal: a log file, CI, nohup
    progress = TrainingProgress(
        "ppo fixed x2", 2_000_000, reward="dense", console=console, every_s=30, clock_fn=clock_
    )
    with progress:
        assert not progress.live
        _chunks(progress, clock_, seconds=7.0)  # 20 chunks, 7 s apart
    lines = buf.getvalue().splitlines()
    assert lines[0].startswith("progress shows the train reward −d² (dense, the study's)")
    assert lines[1].startswith("ppo fixed x2  0/2,000,000 steps (0%)  compiling")
    steps = [int(re.search(r" ([\d,]+)/2,000,000 steps", x)[1].replace(",", "")) for x in lines[2:]]
    # the first chunk, then every 5th (35 s >= 30 s since the last line), and the last one
    assert steps == [100_000, 600_000, 1_100_000, 1_600_000, 2_000_000]
    last = lines[-1]
    assert "ppo fixed x2" in last and "(100%)" in last and "50.0k steps/s" in last
    assert "ret(−d²) -12.345" in last and "SR@50 0.95" in last and "SR@5 0.12" in last
    assert "elapsed 3:13" in last and "ETA 0:00" in last  # 60 + 19 * 7 s
    assert not ANSI.search(buf.getvalue())


def test_quiet_prints_nothing():
    buf = io.StringIO()
    progress = TrainingProgress("x", 10, reward="dense", quiet=True, console=Console(file=buf))
    with progress:
        progress.update(10, METRICS, 1.0)
    assert buf.getvalue() == ""


def test_fit_drops_lowest_priority_first_and_clock_reads():
    parts = [(1, "aaaa"), (3, "bbbb"), (2, "cccc")]
    assert fit(parts, 20) == "aaaa  bbbb  cccc" and fit(parts, 10) == "bbbb  cccc"
    assert fit(parts, 4) == "bbbb"
    assert [clock(s) for s in (0, 62, 3599.6, 3723, None)] == [
        "0:00",
        "1:02",
        "1:00:00",
        "1:02:03",
        "?",
    ]


def test_train_to_a_pipe_prints_plain_progress_and_labelled_returns(tmp_path, capsys):
    argv = ["train", "--run", "p", "--runs-dir", str(tmp_path), "--steps", "512"]
    for item in ("num_envs=16", "rollout_len=8", "minibatches=2", "epochs=2", "hidden=16,16"):
        argv += ["--set", item]
    assert main([*argv, "--set", "updates_per_chunk=2", "--set", "eval_episodes=4"]) == 0
    out = capsys.readouterr().out
    assert "progress shows the train reward" in out
    # no episode ends within 512 steps: "–", not nan
    last = r"512/512 steps \(100%\)  ret\(−d\) –  SR@50 –.*elapsed \d+:\d\d ETA 0:00"
    assert re.search(last, out)
    assert "study return (−d²)" in out  # the final evaluation's figure is named
    assert (tmp_path / "latest").resolve() == tmp_path / "p"
    assert f"run directory: {tmp_path / 'p'} ({tmp_path / 'latest'} points to it: --run" in out
