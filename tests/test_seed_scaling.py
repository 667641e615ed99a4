"""bench/seed_scaling.py's bookkeeping: the first chunk of each run left out of the median, the
bundled budget projected from it, the ratios of many seeds over one."""

from __future__ import annotations

import bench_scripts
import pytest


def test_projected_walls_and_ratios():
    scaling = bench_scripts.load("seed_scaling")

    def run(compile_s, chunks):
        return {"compile_s": compile_s, "chunk_s": chunks, "budget_chunks": 100}

    one = [run(10.0, [9.0, 1.0, 1.2]), run(12.0, [8.0, 0.8, 1.0])]
    many = [run(20.0, [30.0, 4.0, 4.0]), run(20.0, [30.0, 4.0, 4.0])]
    s = scaling.summarise(one, many)
    assert s["one"]["chunk_s"] == pytest.approx(1.0)  # median of 1.0, 1.2, 0.8, 1.0
    assert s["one"]["projected_wall_s"] == pytest.approx(11.0 + 100 * 1.0)
    assert s["many"]["projected_wall_s"] == pytest.approx(20.0 + 400.0)
    assert s["chunk_ratio"] == pytest.approx(4.0)
    assert s["wall_ratio"] == pytest.approx(420.0 / 111.0)
