"""The platform profile: bundled settings at CPU scale without an accelerator, forced either way,
announced in the first line of ``mjx-reach train`` and recorded in the run config."""

from __future__ import annotations

import jax
import pytest

from train import cli, platform, runner
from train.algos import trainer_class
from train.config import RunConfig, bundled_hparams, load_yaml, resolve
from train.offpolicy import CPU_SCALE, OffPolicyConfig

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


@pytest.mark.parametrize("algo", ["sac", "td3", "ddpg", "sac_her", "td3_her"])
@pytest.mark.parametrize("env", [ENV1, ENV2])
def test_off_policy_cpu_profile_is_the_cpu_scale(algo, env):
    cpu_run, cpu = _resolve(algo, env, "cpu")
    gpu_run, gpu = _resolve(algo, env, "gpu")
    assert isinstance(cpu, OffPolicyConfig)
    tuned = load_yaml(bundled_hparams(algo))[platform.CPU_SECTION].get(env, {})
    for key, value in CPU_SCALE.items():  # an env's own cpu entry may retune a size, never up
        expected = tuned.get(key, value)
        assert getattr(cpu, key) == (tuple(expected) if isinstance(expected, list) else expected)
    assert max(cpu.hidden) < max(gpu.hidden) and cpu.num_envs < gpu.num_envs
    assert gpu.num_envs == 1024 and gpu.hidden == (256, 256)
    assert cpu_run.total_steps < gpu_run.total_steps
    assert (cpu_run.platform, gpu_run.platform) == ("cpu", "gpu")
    assert cpu.gamma == gpu.gamma  # the profile changes scale, not the algorithm's settings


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
    expected = 1024 if flag == "gpu" else CPU_SCALE["num_envs"]
    assert seen["cfg"].num_envs == expected and seen["run"].platform == (flag or "cpu")
