"""bench/offpolicy_parts.py times the study's own off-policy cells: the pinned settings with the
committed tuned values at the study's 200,000 steps, and refuses a cell it cannot time."""

from __future__ import annotations

import json
from pathlib import Path

import bench_scripts
import pytest


def test_a_cell_is_its_pinned_settings_with_the_committed_tuned_values():
    parts = bench_scripts.load("offpolicy_parts")
    tuned = json.loads(Path("docs/results/td3_env1/tune.json").read_text())["best_params"]
    trainer, cfg, got, total_steps = parts.study_trainer("td3_env1")
    assert got == tuned and total_steps == 200_000
    for key, value in tuned.items():
        assert getattr(cfg, key) == pytest.approx(value), key
    assert (cfg.num_envs, cfg.batch_size, tuple(cfg.hidden)) == (1, 100, (64, 64))
    assert trainer.cfg is cfg


def test_a_cell_it_cannot_time_is_refused_with_the_list():
    parts = bench_scripts.load("offpolicy_parts")
    with pytest.raises(SystemExit, match="'ppo_env1' is not an off-policy study cell.*td3_env1"):
        parts.study_trainer("ppo_env1")


def test_the_mjx_family_times_the_bundled_settings_with_the_buffer_asked_for():
    """``--family mjx`` is what ``mjx-reach train`` resolves on this CPU (the bundled file and
    the CPU profile, its step budget); ``--buffer-size`` replaces the replay size alone."""
    from train.platform import cpu_settings

    parts = bench_scripts.load("offpolicy_parts")
    profile = cpu_settings("ddpg", "WidowxReach-Random-v0")
    trainer, cfg, tuned, total_steps = parts.study_trainer("ddpg_env2", "mjx", 123_456)
    assert tuned == {} and total_steps == profile["total_steps"]
    assert (cfg.buffer_size, cfg.grad_steps) == (123_456, profile["grad_steps"])
    assert tuple(cfg.hidden) == tuple(profile["hidden"]) and trainer.cfg is cfg
