"""The study's cells reproduce across refactors: two tiny cells against the committed digests."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests import study_golden


@pytest.mark.slow
def test_tiny_study_cells_reproduce_the_committed_digests(tmp_path):
    golden = json.loads(study_golden.GOLDEN.read_text())
    exact = golden["machine"] == study_golden.machine()
    got = study_golden.run_cells(tmp_path)
    assert set(got) == set(golden["cells"])
    for name, expected in golden["cells"].items():
        bad = study_golden.compare(expected, got[name], exact)
        how = "bit for bit" if exact else "to 1e-4 relative (another CPU or jaxlib)"
        assert not bad, f"{name} differs from {study_golden.GOLDEN.name} ({how}):\n" + "\n".join(
            bad[:20]
        )


def test_the_comparison_catches_a_changed_last_bit():
    a = {"eval/x": 0.1, "policy/w/sha256": "ab", "policy/w/sum": 1.0}
    b = dict(a, **{"eval/x": 0.1 + 2**-56})
    assert study_golden.compare(a, b, exact=True) == [f"eval/x: expected 0.1, got {b['eval/x']}"]
    assert study_golden.compare(a, b, exact=False) == []
    assert study_golden.compare(a, dict(a, **{"eval/x": 0.2}), exact=False)
    assert study_golden.compare(a, {k: v for k, v in a.items() if k != "eval/x"}, exact=True)


def test_a_sum_that_cancels_is_compared_against_its_l1_norm():
    """Another CPU moves a near-zero bias sum by more than 1e-4 of itself, not of its weights'."""
    a = {"policy/b/sum": -0.004431, "policy/b/abs_sum": 0.3}
    b = dict(a, **{"policy/b/sum": -0.004430})
    assert study_golden.compare(a, b, exact=False) == []
    assert study_golden.compare(a, dict(a, **{"policy/b/sum": -0.0045}), exact=False)
    assert study_golden.compare(a, b, exact=True)


def test_the_machine_key_names_the_vector_instruction_sets():
    isa = study_golden.machine()["isa"]
    assert isinstance(isa, list) and isa == sorted(isa)
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file() and " avx2 " in cpuinfo.read_text():
        assert "avx2" in isa and "fma" in isa
