"""A check both study-family tests make: a rerun skips a finished cell, and the page rebuilds
byte for byte from a copy of the raw files alone."""

from __future__ import annotations

import shutil
from pathlib import Path

from train import cli


def rerun_skips_and_page_rebuilds(argv: list[str], results: Path, cell: Path, tmp: Path) -> str:
    """Rerun ``argv`` (which wrote ``results`` and its page ``results.md``): ``cell``'s phases
    stay as they were; ``--report-only`` on a copy of ``results`` under ``tmp`` (the same name:
    the page links its files by it) writes the same page. Returns the page's text."""
    phases = (cell / "phases.jsonl").read_text()
    page = results.with_suffix(".md").read_bytes()
    assert cli.main(argv) == 0
    assert (cell / "phases.jsonl").read_text() == phases
    fresh = tmp / results.name
    shutil.copytree(results, fresh)
    assert cli.main(["study", "--report-only", "--out", str(fresh)]) == 0
    assert fresh.with_suffix(".md").read_bytes() == page
    return page.decode()
