"""The README's agents table (eval/readme_table.py) is what the committed raw files say: the
generator's rows from per-cell ``eval.json``/``config.json``, and the README's region equal to
what it writes from ``docs/results/mjx`` (a number typed there by hand fails this test)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from eval import readme_table

ROOT = Path(__file__).resolve().parents[1]
ENV1, ENV2 = "WidowxReach-Fixed-v0", "WidowxReach-Random-v0"


def _cell(root: Path, algo: str, env: str, sr5, sr20, returns, commit="0123456789abcdef"):
    name = f"{algo}_{'env1' if env == ENV1 else 'env2'}"
    d = root / name
    d.mkdir(parents=True)
    det = {
        str(i): {"success_5mm": a, "success_20mm": b, "return": r}
        for i, (a, b, r) in enumerate(zip(sr5, sr20, returns, strict=True))
    }
    ev = {"algo": algo, "env": env, "seeds": list(range(len(sr5))), "episodes": 1000}
    ev |= {"steps_per_seed": 5_001_984, "deterministic": det, "random": {}}
    (d / "eval.json").write_text(json.dumps(ev))
    machine = {"cpu": "AMD EPYC", "cores": 2, "device": "cpu (1 core(s) of 2)"}
    (d / "config.json").write_text(json.dumps({"commit": commit, "machine": machine}))
    return name


def test_the_rows_are_the_raw_files_numbers(tmp_path):
    mjx = tmp_path / "mjx"
    _cell(mjx, "td3_her", ENV2, [1.0, 0.8], [1.0, 1.0], [-0.1, -0.3])
    _cell(mjx, "ppo", ENV2, [0.9, 0.9, 0.6], [1.0, 0.9, 0.8], [-0.2, -0.2, -0.2])
    _cell(mjx, "ppo", ENV1, [1.0], [1.0], [-0.125])
    text = readme_table.table(mjx, "docs/results/mjx")
    rows = [line for line in text.splitlines() if line.startswith("| ") and "---" not in line]
    assert [r.split(" | ")[0:2] for r in rows[1:]] == [
        ["| ppo", "Env1"],
        ["| ppo", "Env2"],
        ["| td3_her", "Env2"],
    ]
    her = rows[3].split(" | ")
    sr5 = f"0.90 ± {np.std([1.0, 0.8], ddof=1):.2f}"
    assert her[2:6] == ["2", sr5, "1.00 ± 0.00", "-0.200 ± 0.141"]
    assert her[6:9] == ["5,001,984", "`0123456789`", "AMD EPYC, cpu (1 core(s) of 2)"]
    assert her[9] == "[eval.json](docs/results/mjx/td3_her_env2/eval.json) |"
    assert rows[1].split(" | ")[3] == "1.00"  # one seed: no std
    assert "1,000 episodes per seed" in text


def test_no_rows_says_so_and_names_the_command(tmp_path):
    text = readme_table.table(tmp_path / "none", "docs/results/mjx")
    assert text.startswith("*No committed rows yet*") and readme_table.COMMAND in text


def test_update_rewrites_only_the_region_between_the_markers(tmp_path):
    mjx = tmp_path / "mjx"
    _cell(mjx, "a2c", ENV1, [1.0, 1.0], [1.0, 1.0], [-0.1, -0.1])
    readme = tmp_path / "README.md"
    before, after = "# Title\n\ntext\n\n", "\n\n## More\n"
    hand = "| a2c | Env1 | 1 | 0.99 |\n"  # typed by hand: no raw file behind it
    readme.write_text(before + readme_table.BEGIN + "\n" + hand + readme_table.END + after)
    assert readme_table.update(readme, mjx, "docs/results/mjx")
    text = readme.read_text()
    assert text.startswith(before + readme_table.BEGIN) and text.endswith(readme_table.END + after)
    assert hand not in text and "| a2c | Env1 | 2 | 1.00 ± 0.00 |" in text
    assert readme_table.update(readme, mjx, "docs/results/mjx") and readme.read_text() == text
    plain = tmp_path / "PLAIN.md"
    plain.write_text("no markers\n")
    assert not readme_table.update(plain, mjx) and plain.read_text() == "no markers\n"
    with pytest.raises(ValueError, match="no agents table markers"):
        readme_table.rewrite("no markers\n", "x")


def test_the_readme_table_is_what_the_committed_raw_files_say():
    """Regenerate with ``make readme-table`` (or ``mjx-reach study --report-only``)."""
    readme = (ROOT / "README.md").read_text()
    region = readme_table.table(ROOT / "docs/results/mjx", "docs/results/mjx")
    assert readme_table.rewrite(readme, region) == readme, (
        "README.md's agents table differs from docs/results/mjx: run `make readme-table`"
    )


def test_the_commit_column_keeps_dirty_and_drops_the_environment_note():
    """A device cell's commit reads 'sha (MJX_REACH_COMMIT)'; a dirty tree's keeps its mark."""
    from eval.readme_table import short_commit

    assert short_commit("681a686 (MJX_REACH_COMMIT)") == "681a686"
    assert short_commit("df3dcbd0cd561187f81668be342e97ebca522848+dirty") == "df3dcbd0cd+dirty"
    assert short_commit("456f7ca36a0123456789") == "456f7ca36a"
