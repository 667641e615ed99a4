"""The platform profile: bundled settings at CPU scale without an accelerator, forced either way,
announced in the first line of ``mjx-reach train`` and recorded in the run config."""

from __future__ import annotations

import dataclasses
import os

import bench_scripts
import jax
import pytest

import mjx_reach
from train import cli, platform, runner
from train.algos import trainer_class
from train.config import ConfigError, RunConfig, resolve, sections

ENV1, ENV2 = "WidowxReach-Fixed-v0", "WidowxReach-Random-v0"


def _resolve(algo: str, env: str, platform_name: str):
    cls = trainer_class(algo)
    obs = "dict" if algo.endswith("_her") else "goal"
    layers = [("--platform", {"platform": platform_name})]
    return resolve(cls.Config, RunConfig(algo=algo, env=env), layers, env, obs)


@pytest.fixture
def detected(monkeypatch):
    """``detected(name)``: make ``auto`` find ``cpu`` or ``gpu``, whatever this host has."""

    def set_backend(name: str):
        monkeypatch.setattr(jax, "default_backend", lambda: name)

    return set_backend


@pytest.mark.parametrize(("backend", "expected"), [("cpu", "cpu"), ("gpu", "gpu"), ("tpu", "gpu")])
def test_auto_follows_the_jax_backend(detected, backend, expected):
    detected(backend)
    assert platform.resolve("auto") == platform.detect() == expected
    assert platform.resolve("cpu") == "cpu" and platform.resolve("gpu") == "gpu"
    run, _ = resolve(trainer_class("ppo").Config, RunConfig(), [], ENV1, "paper")
    assert run.platform == expected  # the resolved value is what config.yaml records


@pytest.mark.parametrize("algo", sorted(platform.CPU_PROFILE))
@pytest.mark.parametrize("env", [ENV1, ENV2])
def test_the_cpu_profile_applies_on_the_cpu_alone(algo, env):
    cpu_run, cpu = _resolve(algo, env, "cpu")
    gpu_run, gpu = _resolve(algo, env, "gpu")
    profile = platform.cpu_settings(algo, env)
    assert profile["num_envs"] < gpu.num_envs and profile["total_steps"] < gpu_run.total_steps
    for key, value in profile.items():
        if key in mjx_reach.ReachConfig.option_names():  # an env option
            assert cpu_run.env_options[key] == value != gpu_run.env_options.get(key)
        else:
            assert getattr(cpu_run if key == "total_steps" else cpu, key) == value
    unscaled = [f.name for f in dataclasses.fields(cpu) if f.name not in profile]
    assert {k: getattr(cpu, k) for k in unscaled} == {k: getattr(gpu, k) for k in unscaled}
    assert (cpu_run.platform, gpu_run.platform) == ("cpu", "gpu")


def test_an_algorithm_without_a_profile_keeps_its_bundled_settings():
    assert "ppo" not in platform.CPU_PROFILE and platform.cpu_settings("ppo", ENV1) == {}
    assert _resolve("ppo", ENV1, "cpu")[1] == _resolve("ppo", ENV1, "gpu")[1]
    assert "CPU-sized already" in platform.banner("cpu", "auto", "ppo")


@pytest.fixture
def tiny_profile(monkeypatch):
    """SAC's CPU profile replaced by sizes found nowhere else (4 envs, 8x8, 1234 steps)."""
    entry = {"default": {"num_envs": 4, "hidden": (8, 8)}, ENV2: {"total_steps": 1234}}
    monkeypatch.setitem(platform.CPU_PROFILE, "sac", entry)


def test_training_and_the_cpu_bench_read_the_one_profile(tiny_profile):
    run, cfg = _resolve("sac", ENV2, "cpu")
    assert (cfg.num_envs, cfg.hidden, run.total_steps) == (4, (8, 8), 1234)
    bench = bench_scripts.load("offpolicy")
    trainer, bench_run = bench.make_trainer("sac", bench.CPU)
    assert (trainer.cfg.num_envs, trainer.cfg.hidden, bench_run.total_steps) == (4, (8, 8), 1234)
    assert trainer.cfg.iterations_per_chunk == bench.CPU["iterations_per_chunk"]


def test_a_bad_profile_key_names_the_profile(monkeypatch):
    monkeypatch.setitem(platform.CPU_PROFILE, "sac", {"default": {"num_env": 4}})
    with pytest.raises(ConfigError, match=r"num_env.*the CPU profile \(train/platform.py\)"):
        _resolve("sac", ENV1, "cpu")


def test_a_hyperparameter_file_has_no_cpu_section():
    """The CPU sizes live in the profile alone: a ``cpu`` section is refused, not ignored."""
    data = {"default": {"gamma": 0.9}, "cpu": {"default": {"num_envs": 4}}}
    with pytest.raises(ConfigError, match="'cpu'"):
        sections(data, ENV1, "goal")


class _Stop(BaseException):  # passes through main, which turns any Exception into exit 70
    pass


@pytest.mark.parametrize(("flag", "shown"), [(None, "cpu (detected)"), ("gpu", "gpu (forced")])
def test_train_announces_its_platform_first(capsys, monkeypatch, detected, tmp_path, flag, shown):
    detected("cpu")  # what auto finds is the host's business; the banner is under test
    seen = {}

    def fake_train(run, algo_cfg, **kwargs):
        seen["run"], seen["cfg"] = run, algo_cfg
        raise _Stop

    monkeypatch.setattr(runner, "train", fake_train)
    args = ["train", "--algo", "sac", "--runs-dir", str(tmp_path), "--run", "r"]
    with pytest.raises(_Stop):
        cli.main(args + (["--platform", flag] if flag else []))
    first = capsys.readouterr().out.splitlines()[0]
    assert first.startswith(f"platform: {shown}")
    expected = 1024 if flag == "gpu" else platform.cpu_settings("sac", ENV1)["num_envs"]
    assert seen["cfg"].num_envs == expected and seen["run"].platform == (flag or "cpu")


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no CPU affinity on this OS")
def test_usable_cores_follow_the_affinity_mask():
    """Pinned to one core (``taskset -c 0``), seed processes are counted for that one core, not
    the machine's (two SB3 seeds on one core doubled each seed's recorded train time)."""
    mask = os.sched_getaffinity(0)  # this thread's; restored below
    try:
        os.sched_setaffinity(0, {min(mask)})
        assert platform.usable_cores() == 1
    finally:
        os.sched_setaffinity(0, mask)
    assert platform.usable_cores() == len(mask)
