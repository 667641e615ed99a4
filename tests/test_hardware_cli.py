"""``mjx-reach-robot``: run against the emulator, refusals, and the ``emulate`` subcommand."""

import json
import os
import select
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import policies
import pytest
from policies import random_layers

from hardware.cli import main
from hardware.config import RobotConfig
from hardware.driver import Driver
from hardware.emulator import Emulator
from hardware.exits import SIGNALS

FAST_TOML = "[bus]\nlatency_timer_ms = 100.0\n[control]\nrate_hz = 1.0\nmoving_speed = 5.0\n"


def write_policy(path, goal="fixed"):
    layers = random_layers(np.random.default_rng(0), "goal", (8,))
    return policies.write_policy(path, layers, goal=goal, algorithm="td3", episode_length=5)


@pytest.fixture(autouse=True)
def _keep_signal_handlers():
    """``main`` ignores the stop signals once a run is over (the process is about to exit);
    put this test process's handlers back."""
    saved = {s: signal.getsignal(s) for s in SIGNALS}
    yield
    for s, handler in saved.items():
        signal.signal(s, handler)


@pytest.fixture
def fast_toml(tmp_path):
    path = tmp_path / "robot.toml"
    path.write_text(FAST_TOML)
    return path


def test_run_writes_logs_and_metrics(tmp_path, fast_toml, capsys):
    policy = write_policy(tmp_path / "p.npz")
    with Emulator.for_config(RobotConfig(), transport="socket") as emu:
        args = ["run", str(policy), "--config", str(fast_toml), "--port", emu.path]
        rc = main(args + ["--goal", "fixed", "--episodes", "2", "--log", str(tmp_path / "log")])
    assert rc == 0
    assert sorted(p.name for p in (tmp_path / "log").iterdir()) == [
        "episode_000.csv",
        "episode_001.csv",
        "metrics.json",
    ]
    assert json.loads((tmp_path / "log" / "metrics.json").read_text())["episodes"] == 2
    assert "success_50mm" in capsys.readouterr().out


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--goal", "random"], "--goal fixed"),
        (["--goal", "fixed", "--config", "/nope.toml"], "no robot config"),
        (["--goal", "fixed", "--episodes", "0"], "--episodes"),
    ],
)
def test_refusals_exit_2_before_the_bus(tmp_path, capsys, extra, words):
    policy = write_policy(tmp_path / "p.npz")
    assert main(["run", str(policy), "--port", "/dev/ttyNOPE", *extra]) == 2
    err = capsys.readouterr().err
    assert "refused" in err and words in err


def test_bad_policy_file_exit_2(tmp_path, capsys):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    assert main(["run", str(junk), "--goal", "fixed"]) == 2
    assert "not a readable .npz policy file" in capsys.readouterr().err


def test_stop_force_broadcasts_while_a_run_holds_the_port(fast_toml, capsys):
    with Emulator.for_config(RobotConfig(), transport="socket") as emu:
        drv = Driver(RobotConfig(latency_timer_ms=100.0, rate_hz=1.0), emu.path).open()
        drv.enable_torque()
        args = ["stop", "--config", str(fast_toml), "--port", emu.path, "--force"]
        assert main(args) == 0
        assert emu.torque() == dict.fromkeys(range(1, 7), 0)
        assert emu.connections == 2  # a second client on the bus beside the holder
        drv.close()


def test_fault_exit_1(tmp_path, fast_toml, capsys):
    policy = write_policy(tmp_path / "p.npz")
    with Emulator.for_config(RobotConfig(), transport="socket") as emu:
        emu.inject(3, "overload", after=12)
        args = ["run", str(policy), "--config", str(fast_toml), "--port", emu.path]
        assert main(args + ["--goal", "fixed", "--episodes", "3"]) == 1
    assert "torque is off" in capsys.readouterr().err


def test_emulate_prints_a_pty_the_driver_can_use():
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.Popen(
        [sys.executable, "-m", "hardware.cli", "emulate"],
        cwd=root,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert select.select([proc.stdout], [], [], 60)[0], "emulate printed nothing in 60 s"
        path = proc.stdout.readline().strip()
        assert os.path.exists(path)
        config = RobotConfig(latency_timer_ms=100.0, rate_hz=1.0)
        with Driver(config, path) as drv:
            assert np.allclose(drv.read_positions(), config.reset_pose, atol=0.003)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=5)


def test_robot_side_imports_only_numpy_sdk_and_stdlib():
    code = (
        "import sys, hardware.cli, hardware.runner, hardware.emulator, hardware.config;"
        "heavy = {'jax', 'torch', 'yaml', 'mujoco', 'gymnasium', 'scipy', 'pandas'};"
        "print(sorted(heavy & {m.split('.')[0] for m in sys.modules}))"
    )
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_stop_turns_torque_off_left_on_by_a_killed_runner(fast_toml, capsys):
    """What `kill -9` leaves (torque on, port closed without torque off), undone by `stop`."""
    with Emulator.for_config(RobotConfig(), transport="socket") as emu:
        drv = Driver(RobotConfig(latency_timer_ms=100.0, rate_hz=1.0), emu.path)
        drv.open()
        drv.enable_torque()
        # while a run holds the port, stop is refused with its pid; --force broadcasts anyway
        assert main(["stop", "--config", str(fast_toml), "--port", emu.path]) == 2
        assert f"in use by another mjx-reach-robot (pid {os.getpid()}" in capsys.readouterr().err
        assert emu.torque() == dict.fromkeys(range(1, 7), 1)  # nothing was sent
        args = ["stop", "--config", str(fast_toml), "--port", emu.path]
        drv.port.closePort()  # gone without a torque-off packet, as after SIGKILL ...
        drv.lock.release()  # ... whose lock the kernel drops with the process
        assert emu.torque() == dict.fromkeys(range(1, 7), 1)
        assert main(args) == 0
        assert emu.torque() == dict.fromkeys(range(1, 7), 0)
        assert "torque is off (read back on 6/6 servos)" in capsys.readouterr().err
        emu.inject(4, "missing")
        assert main(args) == 5
        err = capsys.readouterr().err
        assert "TORQUE MAY BE ON: could not reach servos 4 — switch off the 12 V" in err


def _rewrite_npz(src, dst, raw=None, meta_text=None):
    """A copy of a policy file with one member stored as raw bytes under its name without
    ``.npy`` (``raw``), or the meta JSON replaced."""
    import zipfile

    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            name = item.filename
            if item.filename == raw:
                name, data = raw.removesuffix(".npy"), b'{"format": "mjx-reach-policy"}'
            if meta_text is not None and item.filename == "meta.npy":
                buf = __import__("io").BytesIO()
                np.save(buf, np.array(meta_text))
                data = buf.getvalue()
            zout.writestr(name, data)
    return dst


def _deep(depth):
    return "[" * depth + "]" * depth


@pytest.mark.parametrize(
    "case, words",
    [
        ("member without .npy", "are not .npy arrays"),
        ("kernel without .npy", "are not .npy arrays"),
        ("meta 5000 deep", "nested too deeply"),
        ("meta 40 deep", "nested 42 levels deep"),
        ("seed -1", "--seed = -1"),
        ("episodes 10**9", "--episodes = 1000000000"),
        ("rate_hz nan", "control.rate_hz must be a finite number"),
        ("config not UTF-8", "is not UTF-8 text"),
        ("log under a file", "cannot create or write it"),
    ],
)
def test_malformed_inputs_are_refusals_not_tracebacks(tmp_path, capsys, case, words):
    """Each of these gave a traceback with exit 1 ("fault, torque is off"); now one
    "refused" line with exit 2, and nothing reaches the bus."""
    import json

    policy = write_policy(tmp_path / "p.npz")
    toml = tmp_path / "robot.toml"
    toml.write_text(FAST_TOML)
    extra = []
    if case == "member without .npy":
        policy = _rewrite_npz(policy, tmp_path / "q.npz", raw="meta.npy")
    elif case == "kernel without .npy":
        policy = _rewrite_npz(policy, tmp_path / "q.npz", raw="output/kernel.npy")
    elif case.startswith("meta"):
        import zipfile

        with zipfile.ZipFile(policy) as z:
            meta = json.loads(str(np.load(z.open("meta.npy"))))
        depth = int(case.split()[1])
        meta["env"]["notes"] = "@"
        text = json.dumps(meta).replace('"@"', _deep(depth))
        policy = _rewrite_npz(policy, tmp_path / "q.npz", meta_text=text)
    elif case == "seed -1":
        extra = ["--seed", "-1"]
    elif case == "episodes 10**9":
        extra = ["--episodes", str(10**9)]
    elif case == "rate_hz nan":
        toml.write_text("[control]\nrate_hz = nan\n")
    elif case == "config not UTF-8":
        toml.write_bytes(b"# caf\xe9\n" + FAST_TOML.encode())
    elif case == "log under a file":
        (tmp_path / "file").write_text("x")
        extra = ["--log", str(tmp_path / "file" / "logs")]
    with Emulator.for_config(RobotConfig(), transport="socket") as emu:
        args = ["run", str(policy), "--config", str(toml), "--port", emu.path, "--goal", "fixed"]
        args += ["--episodes", "1"]  # should one get through, keep it short
        assert main(args + extra) == 2
        assert len(emu.received) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error: refused" in err and words in err, err
