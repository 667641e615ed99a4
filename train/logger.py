"""Per-seed learning curves (CSV + TensorBoard) and a progress bar, written between chunks."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from train.rundir import naming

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


def status_text(metrics: dict, rate: float | None = None) -> str:
    """The progress figures, return and success first (they must survive 80 columns):
    means over the rows of a chunk's metrics (NaN-aware: rows with no finished episode)."""

    def mean(key: str) -> float:
        values = np.asarray(metrics[key], dtype=float)
        return float(np.nanmean(values)) if np.isfinite(values).any() else math.nan

    text = (
        f"ret {mean('return'):.3f} SR@50 {mean('success_50mm'):.2f} SR@5 {mean('success_5mm'):.2f}"
    )
    return text if rate is None else f"{text} {_si(rate)}/s"


def _si(value: float) -> str:
    for unit, scale in (("M", 1e6), ("k", 1e3)):
        if value >= scale:
            return f"{value / scale:.1f}{unit}"
    return f"{value:.0f}"


def progress_bar(quiet: bool = False, console: Console | None = None) -> Progress:
    """One line per task: label, figures, a short bar, steps and elapsed time. The figures
    come before the bar, so a narrow terminal cuts the bar, not them. Quiet: shows nothing."""
    return Progress(
        TextColumn("{task.description}"),
        TextColumn("{task.fields[status]}"),
        BarColumn(bar_width=10),
        TextColumn("{task.completed:,.0f}/{task.total:,.0f}"),
        TimeElapsedColumn(),
        console=console,
        disable=quiet,
    )
