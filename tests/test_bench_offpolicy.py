"""bench/offpolicy.py's comparison with the SB3 baseline curve (pure bookkeeping, no training)."""

from __future__ import annotations

import bench_scripts
import pytest


def _bench():
    return bench_scripts.load("offpolicy")


def _row(wall, sr50, sr20, sr5=0.0):
    return {"wall_s": wall, "success_50mm": sr50, "success_20mm": sr20, "success_5mm": sr5}


def test_speedup_is_measured_at_the_success_sb3_first_reached():
    bench = _bench()
    sb3 = {
        "best": {"success_50mm": 0.6, "success_20mm": 0.2, "success_5mm": 0.0},
        "curve": [_row(100, 0.1, 0.0), _row(200, 0.6, 0.1), _row(300, 0.5, 0.2)],
    }
    ours = {
        "time_to_success": [
            {"algo": "sac_her", "curve": [_row(1.0, 0.3, 0.0), _row(2.0, 0.7, 0.3)]},
            {"algo": "td3_her", "curve": [_row(1.5, 0.65, 0.1)]},
        ]
    }
    rows = {(r["algo"], r["metric"]): r for r in bench.versus_sb3(ours, sb3)}
    assert set(rows) == {
        (a, m) for a in ("sac_her", "td3_her") for m in ("success_50mm", "success_20mm")
    }  # SR@5 0: no level to match
    assert rows["sac_her", "success_50mm"]["speedup"] == pytest.approx(200 / 2.0)
    assert rows["sac_her", "success_20mm"]["speedup"] == pytest.approx(300 / 2.0)
    assert rows["td3_her", "success_50mm"]["speedup"] == pytest.approx(200 / 1.5)
    assert rows["td3_her", "success_20mm"]["ours_wall_s"] is None  # never reached: no ratio
    assert "| td3_her | success_20mm | 0.20 | 300 | — | — |" in bench.markdown(
        {"throughput": [], "time_to_success": [], "vs_sb3": list(rows.values())}
    )
