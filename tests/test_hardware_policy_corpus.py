"""A corpus of malformed policy files, each refused by ``mjx-reach-robot run`` before the bus.

The corpus is a table of mutations of one valid file (``MUTATIONS``: name -> what it breaks),
written at test time. For every entry the CLI must exit 2 with one ``error: refused`` line,
no traceback, and the emulator must have received no packet at all.
"""

from __future__ import annotations

import io
import json
import signal
import zipfile

import numpy as np
import pytest
from policies import random_layers, write_policy
from test_hardware_runner import FAST, make_policy

from hardware import exits
from hardware.cli import main
from hardware.emulator import Emulator
from hardware.exits import SIGNALS
from hardware.policy import Policy, PolicyFileError, load_policy
from hardware.runner import Runner


def base(folder):
    """The arrays and meta of a valid 15-16-6 tanh policy for the fixed goal, as exported."""
    layers = random_layers(np.random.default_rng(0), "goal", (16,))
    path = write_policy(folder / "base.npz", layers, normalize=True, episode_length=5)
    with np.load(path) as data:
        arrays = {name: data[name] for name in data.files}
    return arrays, json.loads(str(arrays.pop("meta")))


def _meta(**change):
    def mutate(arrays, meta):
        meta.update(change)
        return arrays, meta

    return mutate


def _sub(section, **change):
    def mutate(arrays, meta):
        meta[section] = dict(meta[section], **change)
        return arrays, meta

    return mutate


def _drop_meta(*keys, section=None):
    def mutate(arrays, meta):
        target = meta if section is None else meta[section]
        for key in keys:
            target.pop(key)
        return arrays, meta

    return mutate


def _array(key, value):
    def mutate(arrays, meta):
        if value is None:
            arrays.pop(key)
        else:
            arrays[key] = value(arrays.get(key)) if callable(value) else value
        return arrays, meta

    return mutate


def _put(key, index, number):
    def change(a):
        a = np.array(a, dtype=np.float64)
        a.flat[index] = number
        return a

    return _array(key, change)


def _raw(data: bytes):
    return lambda arrays, meta: data


def _truncated(arrays, meta):
    return _write_bytes(arrays, meta)[:200]


def _meta_array(value):
    def mutate(arrays, meta):
        arrays["meta"] = value
        return arrays, None

    return mutate


MUTATIONS = {
    # meta entry
    "meta missing": _meta_array(None),
    "meta not JSON": _meta_array(np.array("{not json")),
    "meta a JSON list": _meta_array(np.array("[1, 2]")),
    "meta a 1-d array": _meta_array(np.array(["{}", "{}"])),
    "meta bytes": _meta_array(np.frombuffer(b"{}", dtype=np.uint8)),
    "format foreign": _meta(format="other-policy"),
    "format missing": _drop_meta("format"),
    "version 2": _meta(format_version=2),
    "version a string": _meta(format_version="1"),
    "version true": _meta(format_version=True),
    "activation unknown": _meta(activation="gelu"),
    "activation missing": _drop_meta("activation"),
    "squash unknown": _meta(squash="sigmoid"),
    "squash missing": _drop_meta("squash"),
    "layout unknown": _meta(obs_layout="pixels"),
    "layout missing": _drop_meta("obs_layout"),
    "algorithm missing": _drop_meta("algorithm"),
    "algorithm a number": _meta(algorithm=3),
    "obs_norm missing": _drop_meta("obs_norm"),
    "obs_norm a list": _meta(obs_norm=[True, 1e-8, 10.0]),
    "obs_norm.enabled a string": _sub("obs_norm", enabled="yes"),
    "obs_norm.eps negative": _sub("obs_norm", eps=-1e-8),
    "obs_norm.eps zero": _sub("obs_norm", eps=0),
    "obs_norm.eps NaN": _sub("obs_norm", eps=float("nan")),
    "obs_norm.clip zero": _sub("obs_norm", clip=0.0),
    "obs_norm.clip infinite": _sub("obs_norm", clip=float("inf")),
    "obs_norm.clip missing": _drop_meta("clip", section="obs_norm"),
    "env missing": _drop_meta("env"),
    "env a string": _meta(env="WidowxReach-Fixed-v0"),
    "env.name missing": _drop_meta("name", section="env"),
    "env.name a number": _sub("env", name=1),
    "env.goal unknown": _sub("env", goal="moving"),
    "env.goal missing": _drop_meta("goal", section="env"),
    "env.goal random on a fixed run": _sub("env", goal="random"),
    "episode_length 0": _sub("env", episode_length=0),
    "episode_length negative": _sub("env", episode_length=-5),
    "episode_length huge": _sub("env", episode_length=10**9),
    "episode_length fractional": _sub("env", episode_length=10.5),
    "episode_length a string": _sub("env", episode_length="100"),
    "action_scale 0": _sub("env", action_scale=0.0),
    "action_scale 2": _sub("env", action_scale=2.0),
    "action_scale NaN": _sub("env", action_scale=float("nan")),
    "action_scale a string": _sub("env", action_scale="1"),
    "termination a string": _sub("env", termination="yes"),
    "action_bounds not numbers": _sub("env", action_bounds=["a"] * 6),
    "action_bounds other arm": _sub("env", action_bounds=[0.1] * 6),
    "target_high other arm": _sub("env", target_high=[1.0] * 6),
    "workspace other box": _sub("env", workspace_low=[-1.0, -1.0, 0.0]),
    "reset_pose other pose": _sub("env", reset_pose=[0.0] * 6),
    # arrays: names
    "output kernel missing": _array("output/kernel", None),
    "output bias missing": _array("output/bias", None),
    "hidden bias missing": _array("hidden_0/bias", None),
    "hidden layer gap": lambda a, m: (
        {("hidden_1" + k[8:] if k.startswith("hidden_0") else k): v for k, v in a.items()},
        m,
    ),
    "unknown entry": _array("critic/kernel", np.zeros((15, 1))),
    "obs_mean missing": _array("obs_mean", None),
    "obs_var missing": _array("obs_var", None),
    # arrays: shapes
    "kernel 1-d": _array("hidden_0/kernel", np.zeros(15 * 16)),
    "kernel 3-d": _array("hidden_0/kernel", np.zeros((15, 16, 1))),
    "bias 2-d": _array("hidden_0/bias", np.zeros((16, 1))),
    "bias too short": _array("hidden_0/bias", np.zeros(15)),
    "chain broken": _array("output/kernel", np.zeros((8, 6))),
    "input for another layout": _array("hidden_0/kernel", np.zeros((9, 16))),
    "five actions": lambda a, m: (
        dict(a, **{"output/kernel": np.zeros((16, 5)), "output/bias": np.zeros(5)}),
        m,
    ),
    "seven actions": lambda a, m: (
        dict(a, **{"output/kernel": np.zeros((16, 7)), "output/bias": np.zeros(7)}),
        m,
    ),
    "zero-width layer": lambda a, m: (
        dict(
            a,
            **{
                "hidden_0/kernel": np.zeros((15, 0)),
                "hidden_0/bias": np.zeros(0),
                "output/kernel": np.zeros((0, 6)),
            },
        ),
        m,
    ),
    "obs_mean wrong size": _array("obs_mean", np.zeros(9)),
    "obs_var 2-d": _array("obs_var", np.ones((15, 1))),
    # arrays: values and dtypes
    "NaN weight": _put("hidden_0/kernel", 7, np.nan),
    "infinite bias": _put("output/bias", 2, np.inf),
    "NaN obs_mean": _put("obs_mean", 0, np.nan),
    "negative obs_var": _put("obs_var", 3, -0.5),
    "huge weight": _put("output/kernel", 0, 1e300),
    "integer kernel": _array("hidden_0/kernel", lambda k: np.round(k).astype(np.int64)),
    "complex kernel": _array("hidden_0/kernel", lambda k: k.astype(np.complex128)),
    "string bias": _array("output/bias", np.array(["0"] * 6)),
    "boolean bias": _array("output/bias", np.zeros(6, dtype=bool)),
    # the file itself
    "empty file": _raw(b""),
    "not a zip": _raw(b"not a zip file at all"),
    "truncated": _truncated,
    "a zip of text": _raw(b"PK\x05\x06" + b"\x00" * 18),
}


def _write_bytes(arrays, meta) -> bytes:
    if meta is not None:
        arrays = dict(arrays, meta=np.array(json.dumps(meta)))
    arrays = {k: v for k, v in arrays.items() if v is not None}
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def write(path, name) -> None:
    arrays, meta = base(path.parent)
    out = MUTATIONS[name](arrays, meta)
    path.write_bytes(out if isinstance(out, bytes) else _write_bytes(*out))


@pytest.fixture(autouse=True)
def _keep_signal_handlers():
    """``main`` ignores the stop signals once a run is over; put the test's handlers back."""
    saved = {s: signal.getsignal(s) for s in SIGNALS}
    yield
    for s, handler in saved.items():
        signal.signal(s, handler)


def _touched(name, folder) -> set[str]:
    """What mutation ``name`` changes in the base file: array names, meta keys (``env.goal``,
    ``obs_norm.eps``), ``meta`` for the meta entry itself, ``file`` for the raw bytes."""
    arrays, meta = base(folder)
    out = MUTATIONS[name](*base(folder))
    if isinstance(out, bytes):
        return {"file"}
    new_arrays, new_meta = out
    touched = {
        key
        for key in arrays.keys() | new_arrays.keys()
        if key not in arrays
        or key not in new_arrays
        or np.shape(arrays[key]) != np.shape(new_arrays[key])
        or np.asarray(arrays[key]).dtype != np.asarray(new_arrays[key]).dtype
        or not np.array_equal(arrays[key], new_arrays[key], equal_nan=True)
    }
    if new_meta is None:
        return touched | {"meta"}
    for key in meta.keys() | new_meta.keys():
        old, new = meta.get(key), new_meta.get(key)
        if isinstance(old, dict) and isinstance(new, dict):
            touched |= {f"{key}.{k}" for k in old.keys() | new.keys() if old.get(k) != new.get(k)}
        elif json.dumps(old) != json.dumps(new):
            touched.add(key)
    return touched


def test_the_corpus_breaks_every_part_the_reader_checks_and_its_base_file_runs(tmp_path):
    touched = {name: _touched(name, tmp_path) for name in MUTATIONS}
    assert [name for name, parts in touched.items() if not parts] == []  # no no-op entry
    covered = set().union(*touched.values())
    arrays, meta = base(tmp_path)
    checked_meta = set(meta) - {"seed", "metrics"}  # what the run is told, not checked
    env_checks = {"name", "goal", "episode_length", "action_scale", "termination"}
    assert set(arrays) | checked_meta | {"meta", "file"} <= covered
    assert {f"obs_norm.{k}" for k in meta["obs_norm"]} <= covered
    assert {f"env.{k}" for k in env_checks} <= covered
    assert {"env.action_bounds", "env.target_high", "env.reset_pose"} <= covered  # another arm
    path = tmp_path / "good.npz"
    path.write_bytes(_write_bytes(*base(tmp_path)))
    Runner(FAST, load_policy(path), "fixed", "/dev/null")  # accepted without a port


def test_every_malformed_file_is_refused_before_the_bus(tmp_path, capsys):
    toml = tmp_path / "robot.toml"
    toml.write_text("[bus]\nlatency_timer_ms = 100.0\n[control]\nrate_hz = 1.0\n")
    tracebacks, accepted, chatty = [], [], []
    with Emulator.for_config(FAST, transport="socket") as emu:
        for i, name in enumerate(MUTATIONS):
            path = tmp_path / f"bad_{i:02d}.npz"
            write(path, name)
            args = ["run", str(path), "--config", str(toml), "--port", emu.path, "--goal", "fixed"]
            try:
                code = main([*args, "--episodes", "1"])
            except Exception as exc:  # noqa: BLE001 - what the test counts
                tracebacks.append((name, repr(exc)))
                continue
            err = capsys.readouterr().err.strip().splitlines()
            if code != exits.REFUSED:
                accepted.append((name, code))
            elif len(err) != 1 or not err[0].startswith("error: refused"):
                chatty.append((name, err))
        assert tracebacks == [] and accepted == [] and chatty == []
        assert len(emu.received) == 0  # not one packet for any of them


def test_a_non_finite_test_action_is_refused_before_the_bus(tmp_path):
    good = make_policy(tmp_path / "p.npz")

    class NaNPolicy(Policy):
        def act(self, obs):
            return np.full(6, np.nan)

    broken = NaNPolicy(good.layers, good.obs_mean, good.obs_var, good.meta)
    with pytest.raises(PolicyFileError, match="test action at the reset pose"):
        Runner(FAST, broken, "fixed", "/dev/null")


def test_act_takes_a_gymnasium_dict_observation(tmp_path):
    from hardware import observation

    policy = make_policy(tmp_path / "p.npz", layout="dict")
    q = np.asarray(FAST.reset_pose)
    obs = observation.build("dict", q, np.asarray(FAST.fixed_goal))
    flat = np.concatenate([obs["achieved_goal"], obs["desired_goal"], obs["observation"]])
    np.testing.assert_array_equal(policy.act(obs), policy.act(flat))
    with pytest.raises(ValueError, match="observation has 9 values"):
        policy.act(obs["observation"])


def test_act_reads_a_dict_base_observation_as_goal_base(tmp_path):
    """A ``dict_base`` file reads the Gymnasium dict as the robot's own ``goal_base`` vector of
    the same joints and goal, not as the dict's values."""
    from hardware import observation

    policy = make_policy(tmp_path / "p.npz", layout="dict_base")
    q = np.r_[2.4, np.asarray(FAST.reset_pose)[1:]]  # the base turned: the frames differ
    goal = np.asarray(FAST.fixed_goal)
    obs = observation.build("dict_base", q, goal)
    base = observation.build("goal_base", q, goal)
    np.testing.assert_array_equal(policy.act(obs), policy.act(base))
    assert np.abs(policy.act(obs) - policy.act(observation.policy_input("dict", obs))).max() > 0


def test_zip_module_is_what_npz_uses(tmp_path):
    """The 'truncated' entry really is a cut zip (so the corpus tests the reader's guard)."""
    arrays, meta = base(tmp_path)
    data = _write_bytes(arrays, meta)
    assert zipfile.is_zipfile(io.BytesIO(data)) and not zipfile.is_zipfile(io.BytesIO(data[:200]))
