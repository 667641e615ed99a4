"""Per-seed learning curves (CSV + TensorBoard) and the progress line, written between chunks."""

from __future__ import annotations

import csv
import math
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import Progress, ProgressColumn
from rich.text import Text

from mjx_reach.rundir import naming

CURVE = "curve.csv"


class CurveLogger:
    """Appends one row per chunk to ``seed_<k>/curve.csv`` and to TensorBoard event files
    (flushed with each row, so a failed write surfaces here, naming its path)."""

    def __init__(self, run_dir: Path, seeds: list[int], resume_step: int | None = None):
        from tensorboardX import SummaryWriter

        self.paths = {s: run_dir / f"seed_{s}" / CURVE for s in seeds}
        self.writers = {}
        self.columns: list[str] | None = None
        for seed, path in self.paths.items():
            path.parent.mkdir(parents=True, exist_ok=True)
            if resume_step is not None and path.exists():
                self._truncate(path, resume_step)
            self.writers[seed] = SummaryWriter(str(path.parent / "tb"))

    @staticmethod
    def _truncate(path: Path, step: int) -> None:
        """Drop rows logged after the checkpoint a resumed run restarts from."""
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
        if not rows:
            return
        keep = [r for r in rows if _step_of(r) <= step]  # a row cut short by a full disk: dropped
        with open(path, "w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(keep)

    def log(self, seed: int, row: dict) -> None:
        path = self.paths[seed]
        new = not path.exists() or path.stat().st_size == 0
        with naming(path), open(path, "a", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(row))
            if new:
                writer.writeheader()
            writer.writerow(row)
        step = int(row["env_steps"])
        with naming(path.parent / "tb"):
            for key, value in row.items():
                if key != "env_steps" and isinstance(value, float) and math.isfinite(value):
                    self.writers[seed].add_scalar(key, value, step)
            self.writers[seed].flush()

    def close(self) -> None:
        for writer in self.writers.values():
            writer.close()


def _step_of(row: dict) -> float:
    """A curve row's env step, or infinity for a row that is not whole."""
    try:
        return float(row["env_steps"]) if None not in row.values() else math.inf
    except (TypeError, ValueError):
        return math.inf


REWARD_LABELS = {
    "dense": "−d²",
    "distance": "−d",
    "sparse": "−[d>r]",
    "distance_sparse": "−d−[d>r]",
    "distance_bonus": "−d+[d≤r]",
    "distance_cone": "−d+(1−d/r)⁺",
    "action_penalty": "−d²−c|a|²",
    "progress": "Δd",
}
"""Short formula of each ``reward`` option (mjx_reach.task.REWARDS; r the sparse threshold)."""


def reward_note(reward: str) -> str:
    """The line that says which return progress shows and which one evaluation scores."""
    study = "the study's" if reward == "dense" else "not the study's"
    return (
        f"progress shows the train reward {REWARD_LABELS[reward]} ({reward}, {study}); "
        "evaluation scores the study return −d²"
    )


def _mean(metrics: dict, key: str, digits: int) -> str:
    """NaN-aware mean over a chunk's rows (rows with no finished episode are NaN); ``–``
    while no episode has finished."""
    values = np.asarray(metrics.get(key, math.nan), dtype=float)
    return f"{np.nanmean(values):.{digits}f}" if np.isfinite(values).any() else "–"


def status_text(metrics: dict, rate: float | None = None, reward: str | None = None) -> str:
    """The progress figures, return and success first: means over a chunk's rows; with
    ``reward``, the return is labelled with its formula (``ret(−d)``)."""
    ret = "ret" if reward is None else f"ret({REWARD_LABELS[reward]})"
    text = (
        f"{ret} {_mean(metrics, 'return', 3)} SR@50 {_mean(metrics, 'success_50mm', 2)} "
        f"SR@5 {_mean(metrics, 'success_5mm', 2)}"
    )
    return text if rate is None else f"{text} {_si(rate)}/s"


def _si(value: float) -> str:
    for unit, scale in (("M", 1e6), ("k", 1e3)):
        if value >= scale:
            return f"{value / scale:.1f}{unit}"
    return f"{value:.0f}"


def clock(seconds: float | None) -> str:
    """``m:ss`` under an hour, ``h:mm:ss`` after, ``?`` when unknown."""
    if seconds is None or not math.isfinite(seconds):
        return "?"
    s = int(round(seconds))
    h, rest = divmod(s, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"


def fit(parts: list[tuple[int, str]], width: int) -> str:
    """Join ``(priority, text)`` parts with two spaces, dropping the lowest priorities first
    until the line fits ``width`` columns."""
    kept = list(parts)
    while len(kept) > 1 and len("  ".join(t for _, t in kept)) > width:
        kept.remove(min(kept, key=lambda p: p[0]))
    return "  ".join(t for _, t in kept)[:width]


class TrainingProgress:
    """Progress of a JAX training run, after each chunk.

    On a terminal: one live line (rich) that fits the console width (80 columns included):
    label, steps, return (labelled with its reward), SR@50, SR@5, steps/s, elapsed and ETA;
    when it is narrow the label goes first, then SR@5 and steps/s; elapsed and ETA stay.
    Elsewhere (a log file, CI, nohup): one plain line every ``every_s`` seconds and after the
    last chunk.
    ``quiet``: nothing. The ETA extrapolates the steps/s measured since the first chunk
    (the first includes the compile); it shows ``?`` before the second chunk.
    """

    def __init__(
        self,
        label: str,
        total: int,
        completed: int = 0,
        reward: str | None = None,
        quiet: bool = False,
        console: Console | None = None,
        every_s: float = 30.0,
        clock_fn=time.monotonic,
    ):
        self.label, self.total, self.completed, self.reward = label, total, completed, reward
        self.quiet, self.every_s, self.now = quiet, every_s, clock_fn
        self.console = console or Console()
        self.live = not quiet and self.console.is_terminal
        self.status: dict | None = None
        self.rate: float | None = None
        self.start = self.now()
        self.first: tuple[float, int] | None = None  # (time, steps) after the first chunk
        self.printed_at: float | None = None
        self.pending = False  # a plain line not printed yet
        self._progress = None

    def __enter__(self):
        if not self.quiet and self.reward is not None:
            self.console.print(reward_note(self.reward), highlight=False, soft_wrap=True)
        if self.live:
            self._progress = Progress(_LineColumn(self), console=self.console)
            self._progress.__enter__()
            self._progress.add_task(self.label, total=self.total)
        elif not self.quiet:  # the first chunk compiles first: say so rather than nothing
            print(self.line(10_000, plain=True), file=self.console.file, flush=True)
        return self

    def __exit__(self, *exc):
        if self._progress is not None:
            self._progress.__exit__(*exc)
        elif self.pending:
            self._print_plain(force=True)

    def eta(self) -> float | None:
        """Seconds left at the mean speed since the first chunk (None before the second)."""
        now = self.now()
        if self.first is None or now <= self.first[0] or self.completed <= self.first[1]:
            return None
        speed = (self.completed - self.first[1]) / (now - self.first[0])
        return (self.total - self.completed) / speed

    def update(self, completed: int, metrics: dict, rate: float) -> None:
        """After a chunk: env steps done per seed, the chunk's metrics, its env steps/s (all
        seeds)."""
        self.completed, self.rate = completed, rate
        self.status = metrics
        if self.first is None:
            self.first = (self.now(), completed)
        if self._progress is not None:
            self._progress.refresh()
        elif not self.quiet:
            self.pending = True
            self._print_plain(force=completed >= self.total)

    def line(self, width: int, plain: bool = False) -> str:
        """The progress line at ``width`` columns (``plain``: the log-file wording)."""
        elapsed = clock(self.now() - self.start)
        share = f"{self.completed / self.total:.0%}" if self.total else ""
        if plain:
            steps = f"{self.completed:,}/{self.total:,} steps ({share})"
            elapsed = f"elapsed {elapsed}"
        else:
            steps = f"{share} {_si(self.completed)}/{_si(self.total)}"
        if self.status is None:
            compiling = "compiling (the first chunk waits for it)…"
            return fit([(9, self.label), (8, steps), (7, compiling), (6, elapsed)], width)
        ret = "ret" if self.reward is None else f"ret({REWARD_LABELS[self.reward]})"
        rate = f"{_si(self.rate)} steps/s" if plain else f"{_si(self.rate)}/s"
        parts = [
            (2, self.label),
            (8, steps),
            (7, f"{ret} {_mean(self.status, 'return', 3)}"),
            (6, f"SR@50 {_mean(self.status, 'success_50mm', 2)}"),
            (3, f"SR@5 {_mean(self.status, 'success_5mm', 2)}"),
            (4, rate),
            (9, f"{elapsed} ETA {clock(self.eta())}"),
        ]
        return fit(parts, width)

    def _print_plain(self, force: bool) -> None:
        now = self.now()
        if force or self.printed_at is None or now - self.printed_at >= self.every_s:
            self.printed_at, self.pending = now, False
            print(self.line(10_000, plain=True), file=self.console.file, flush=True)


class _LineColumn(ProgressColumn):
    """Renders ``TrainingProgress.line`` at the console width, refreshed live."""

    def __init__(self, owner: TrainingProgress):
        super().__init__()
        self.owner = owner

    def render(self, task) -> Text:
        return Text(self.owner.line(self.owner.console.width - 1), no_wrap=True)
