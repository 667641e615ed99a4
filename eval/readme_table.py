"""The README's agents table, written from committed raw results only.

``table(mjx_dir)`` has one row per cell of ``mjx-reach study``'s ``mjx`` family (the bundled
settings, 10 seeds in one program) from its ``eval.json`` and ``config.json``: seeds, the
deterministic SR@5 mm, SR@20 mm and −d² return (mean ± sample std over seeds), the commit and
machine that produced it and a link to the raw file. ``update(readme, mjx_dir)`` rewrites the
region between ``BEGIN`` and ``END`` in the README; a number typed there by hand is overwritten,
and a test fails when the README differs from what this writes from the committed files.
``python -m eval.readme_table`` (``make readme-table``) runs it on ``README.md``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from eval.report import markdown_table
from eval.study import ENV_LABELS, seed_stats, seeds_label

BEGIN = (
    "<!-- agents table: written by `make readme-table` (eval/readme_table.py) from "
    "docs/results/mjx/<cell>/eval.json; edits by hand are overwritten -->"
)
END = "<!-- end of the agents table -->"
RESULTS = Path("docs/results/mjx")
ALGO_ORDER = ("ppo", "a2c", "trpo", "acktr", "sac", "td3", "ddpg", "sac_her", "td3_her")
COMMAND = "mjx-reach study --families mjx --commit"
"""What fills ``docs/results/mjx`` (the README says so until a row is committed)."""


def short_commit(recorded: str) -> str:
    """``config.json``'s commit for the table: 10 hex digits, ``+dirty`` kept (the tree differed
    from that commit), a ``(MJX_REACH_COMMIT)`` note dropped."""
    sha, _, dirty = recorded.split()[0].partition("+")
    return sha[:10] + ("+" + dirty if dirty else "")


def _stats(cell: dict, key: str, digits: int) -> str:
    s = seed_stats([m.get(key) for m in cell["deterministic"].values()])
    text = f"{s['mean']:.{digits}f}"
    return text + (f" ± {s['std']:.{digits}f}" if s["n"] > 1 else "")


def _machine(config: dict) -> str:
    m = config.get("machine") or {}
    if m:
        return f"{m['cpu']}, {m['device']}"
    return config.get("versions", {}).get("platform", "–")


def rows(mjx_dir: Path, link: str) -> list[list[str]]:
    """One row per cell with an ``eval.json`` under ``mjx_dir``: our algorithm order, Env1
    first; ``link`` is the directory as the README links to it."""
    cells = []
    for path in Path(mjx_dir).glob("*/eval.json"):
        ev = json.loads(path.read_text())
        config = json.loads((path.parent / "config.json").read_text())
        cells.append((path.parent.name, ev, config))
    envs = list(ENV_LABELS)
    order = {a: i for i, a in enumerate(ALGO_ORDER)}
    cells.sort(key=lambda c: (envs.index(c[1]["env"]), order.get(c[1]["algo"], 99), c[0]))
    return [
        [
            ev["algo"],
            ENV_LABELS[ev["env"]].split(" ")[0],
            seeds_label(ev),
            _stats(ev, "success_5mm", 2),
            _stats(ev, "success_20mm", 2),
            _stats(ev, "return", 3),
            f"{ev['steps_per_seed']:,}",
            f"`{short_commit(config['commit'])}`",
            _machine(config),
            f"[eval.json]({link}/{name}/eval.json)",
        ]
        for name, ev, config in cells
    ]


def table(mjx_dir: Path = RESULTS, link: str = str(RESULTS)) -> str:
    """The region between the markers (without them)."""
    body = rows(mjx_dir, link)
    if not body:
        return (
            f"*No committed rows yet*: `{COMMAND}` trains the 18 cells (9 agents × Env1/Env2, "
            f"10 seeds each, the bundled settings) and commits their raw files under {link}/.\n"
        )
    headers = ["Agent", "Env", "Seeds", "SR@5mm", "SR@20mm", "Return (−d²)", "Steps / seed"]
    headers += ["Commit", "Machine", "Raw file"]
    return (
        markdown_table(headers, body)
        + f"\nDeterministic evaluation, {_episodes(mjx_dir)} episodes per seed; mean ± sample std "
        f"over seeds (`{COMMAND}`; all rows and the study's: [docs/results.md](docs/results.md)).\n"
    )


def _episodes(mjx_dir: Path) -> str:
    counts = {json.loads(p.read_text())["episodes"] for p in Path(mjx_dir).glob("*/eval.json")}
    return "/".join(f"{n:,}" for n in sorted(counts))


def rewrite(text: str, region: str, where: str = "README.md") -> str:
    """``text`` with the region between ``BEGIN`` and ``END`` replaced by ``region``."""
    start, end = text.find(BEGIN), text.find(END)
    if start < 0 or end < start:
        raise ValueError(f"{where} has no agents table markers ({BEGIN} ... {END})")
    return text[: start + len(BEGIN)] + "\n\n" + region + "\n" + text[end:]


def update(readme: Path, mjx_dir: Path = RESULTS, link: str = str(RESULTS)) -> bool:
    """Rewrite ``readme``'s agents table from ``mjx_dir``; False (nothing written) when it has
    no markers."""
    text = Path(readme).read_text()
    if BEGIN not in text:
        return False
    new = rewrite(text, table(mjx_dir, link), str(readme))
    if new != text:
        Path(readme).write_text(new)
    return True


if __name__ == "__main__":
    readme = Path(sys.argv[1] if len(sys.argv) > 1 else "README.md")
    if not update(readme):
        sys.exit(f"{readme} has no agents table markers ({BEGIN} ... {END})")
    print(f"wrote the agents table of {readme} from {RESULTS}")
