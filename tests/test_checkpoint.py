"""Checkpoints verified on restore: each kind of damage to the latest step is detected, that step
is set aside with a warning, and the previous intact one is restored bit for bit."""

from __future__ import annotations

import json
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from train.checkpoint import CORRUPT, DIGEST, Checkpointer, CheckpointError


def _state(offset: float) -> dict:
    """A small training-state-like tree: float arrays, an int counter and a PRNG key."""
    return {
        "params": {"w": jnp.arange(4096, dtype=jnp.float32).reshape(64, 64) + offset},
        "step": jnp.int32(offset),
        "key": jax.random.PRNGKey(int(offset)),
    }


@pytest.fixture
def saved(tmp_path):
    """A checkpoint directory with intact steps 1 and 2 (2 holds ``_state(2)``)."""
    directory = tmp_path / "checkpoints"
    ckpt = Checkpointer(directory)
    ckpt.save(1, _state(1.0))
    ckpt.save(2, _state(2.0))
    ckpt.close()
    return directory


def _restore(directory, like):
    """Open ``directory`` and restore its newest intact step, closing the manager either way."""
    ckpt = Checkpointer(directory)
    try:
        return ckpt.restore(like)
    finally:
        ckpt.close()


def _files(step_dir):
    return sorted(p for p in step_dir.rglob("*") if p.is_file() and p.name != DIGEST)


def _largest(step_dir):
    return max(_files(step_dir), key=lambda p: p.stat().st_size)


def _flip(path, positions) -> None:
    data = bytearray(path.read_bytes())
    for i in positions:
        data[i % len(data)] ^= 0x01
    path.write_bytes(bytes(data))


def _named(step_dir, name):
    return next(p for p in _files(step_dir) if p.name == name)


def _truncate(d):
    p = _largest(d)
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _flip_one_bit(d):
    _flip(_largest(d), [_largest(d).stat().st_size // 2])


def _flip_16_bytes(d):
    rng = np.random.default_rng(0)
    for path in rng.choice(_files(d), 16):
        _flip(path, [int(rng.integers(0, 1 << 20))])


def _empty_dir(d):
    for child in d.iterdir():
        shutil.rmtree(child) if child.is_dir() else child.unlink()


CORRUPTIONS = {
    "truncated data file": _truncate,
    "one flipped bit in the data": _flip_one_bit,
    "16 flipped bytes across files": _flip_16_bytes,
    "deleted data file": lambda d: _largest(d).unlink(),
    "deleted OCDBT manifest": lambda d: _named(d, "manifest.ocdbt").unlink(),
    "garbage array metadata": lambda d: _named(d, "_METADATA").write_text("{not json"),
    "garbage checkpoint metadata": lambda d: _named(d, "_CHECKPOINT_METADATA").write_bytes(b"\0"),
    "zero-length sharding file": lambda d: _named(d, "_sharding").write_bytes(b""),
    "bytes appended": lambda d: _largest(d).write_bytes(_largest(d).read_bytes() + b"x"),
    "emptied step directory": _empty_dir,
    "deleted digest": lambda d: (d / DIGEST).unlink(),
    "garbage digest": lambda d: (d / DIGEST).write_text("]]"),
}


@pytest.mark.parametrize("kind", CORRUPTIONS)
def test_a_corrupt_latest_checkpoint_falls_back_to_the_previous_one(saved, capsys, kind):
    CORRUPTIONS[kind](saved / "2")
    ckpt = Checkpointer(saved)
    warning = capsys.readouterr().err
    assert "checkpoint 2" in warning and "corrupt" in warning and "using checkpoint 1" in warning
    assert len(warning.strip().splitlines()) == 1
    assert ckpt.latest() == 1
    step, state = ckpt.restore(jax.eval_shape(lambda: _state(0.0)))
    assert step == 1
    for got, want in zip(jax.tree.leaves(state), jax.tree.leaves(_state(1.0)), strict=True):
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
    assert (saved / CORRUPT / "2").is_dir() and not (saved / "2").exists()
    ckpt.save(2, _state(20.0))  # the resumed run saves step 2 again, cleanly
    ckpt.close()
    assert capsys.readouterr().err == ""
    step, state = _restore(saved, _state(0.0))
    assert step == 2 and float(state["params"]["w"][0, 0]) == 20.0


def test_intact_checkpoints_restore_without_a_warning(saved, capsys):
    step, state = _restore(saved, _state(0.0))
    assert capsys.readouterr().err == ""
    assert step == 2 and int(state["step"]) == 2
    np.testing.assert_array_equal(state["key"], jax.random.PRNGKey(2))
    digest = json.loads((saved / "2" / DIGEST).read_text())
    assert digest["step"] == 2 and len(digest["files"]) >= 5


def test_every_checkpoint_corrupt_is_one_clear_error(saved, capsys):
    _flip_one_bit(saved / "1")
    _truncate(saved / "2")
    with pytest.raises(CheckpointError) as error:
        _restore(saved, _state(0.0))
    assert "no intact checkpoint is left" in capsys.readouterr().err
    message = str(error.value)
    assert "\n" not in message and "step 1:" in message and "step 2:" in message
    assert "without --resume" in message


def test_unfinished_saves_and_stray_entries_are_ignored(saved, capsys):
    (saved / "3.orbax-checkpoint-tmp-1234").mkdir()  # a save killed before Orbax committed it
    (saved / "notes.txt").write_text("mine")
    step, _ = _restore(saved, _state(0.0))
    assert step == 2 and capsys.readouterr().err == ""


def test_checkpoints_without_digests_restore_with_a_warning(saved, capsys):
    for step in (1, 2):
        (saved / str(step) / DIGEST).unlink()
    step, state = _restore(saved, _state(0.0))
    assert step == 2 and int(state["step"]) == 2
    assert "no digests" in capsys.readouterr().err


def test_a_state_of_another_shape_is_refused_in_one_line(saved):
    other = {**_state(0.0), "params": {"w": jnp.zeros((8, 8), jnp.float32)}}
    with pytest.raises(CheckpointError, match="does not fit this run's training state"):
        _restore(saved, other)
