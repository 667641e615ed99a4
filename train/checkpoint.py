"""Orbax checkpoints of the whole (seed-batched) training state, for ``--resume``, verified.

Each saved step gets a digest file listing the size and SHA-256 of every file Orbax wrote for
it. When a run's checkpoints are opened, every step is checked against its digest; one that
fails (a truncated, deleted, rewritten or bit-flipped file, an emptied directory, a missing
digest) is moved to ``checkpoints/corrupt/<step>`` with a one-line warning, so ``latest()`` and
``restore()`` use the newest intact step and a later save of that step number starts clean.
In a multi-process run every process writes its shards and the primary alone the digests and
the moves (``train.parallel``). A save that fails for want of space or an I/O error removes what
it wrote of its step and raises an ``OSError`` naming that step's directory; the steps saved
before it stay intact.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import sys
from pathlib import Path

import jax
import orbax.checkpoint as ocp

from mjx_reach.errors import ConfigError
from train import parallel

DIGEST = "mjx_reach_digest.json"
CORRUPT = "corrupt"
IO_FAILURES = {
    "No space left": errno.ENOSPC,
    "Disk quota exceeded": errno.EDQUOT,
    "Read-only file system": errno.EROFS,
    "Input/output error": errno.EIO,
}
"""Words of a storage failure in an error Orbax or TensorStore raises as another type."""


class CheckpointError(ConfigError):
    """No usable checkpoint: the message says which steps were bad and why, in one line."""


def file_digest(step_dir: Path) -> dict:
    """``{relative path: [size, sha256]}`` of every file under ``step_dir`` but the digest."""
    out = {}
    for path in sorted(step_dir.rglob("*")):
        if path.is_file() and path.name != DIGEST:
            sha = hashlib.sha256()
            with path.open("rb") as f:
                for block in iter(lambda f=f: f.read(1 << 22), b""):
                    sha.update(block)
            out[str(path.relative_to(step_dir))] = [path.stat().st_size, sha.hexdigest()]
    return out


def problem(step_dir: Path) -> str | None:
    """Why the checkpoint in ``step_dir`` cannot be trusted, or None if it matches its digest."""
    try:
        saved = json.loads((step_dir / DIGEST).read_text())["files"]
        if not isinstance(saved, dict) or not saved:
            raise ValueError
    except FileNotFoundError:
        return "it has no digest (the run may have stopped while saving it)"
    except (ValueError, KeyError, TypeError, UnicodeDecodeError):
        return f"its digest {DIGEST} is unreadable"
    now = file_digest(step_dir)
    for name, (size, sha) in saved.items():
        if name not in now:
            return f"{name} is missing"
        if now[name][0] != size:
            return f"{name} has {now[name][0]} bytes, {size} when saved (truncated or rewritten)"
        if now[name][1] != sha:
            return f"{name} changed since it was saved (flipped or overwritten bytes)"
    return None


def _steps(directory: Path) -> list[int]:
    """Step numbers of the checkpoint directories in ``directory``, newest first."""
    if not directory.is_dir():
        return []
    steps = [int(p.name) for p in directory.iterdir() if p.is_dir() and p.name.isdigit()]
    return sorted(steps, reverse=True)


class Checkpointer:
    """Synchronous saves (a killed run keeps its last complete checkpoint), two kept, each
    verified against its digest when the directory is opened."""

    def __init__(self, directory: Path):
        self.directory = Path(directory).resolve()
        self.skipped = self._set_aside_corrupt() if parallel.is_primary() else {}
        parallel.sync("checkpoints verified")  # the others open what the primary left
        options = ocp.CheckpointManagerOptions(max_to_keep=2, enable_async_checkpointing=False)
        self.manager = ocp.CheckpointManager(self.directory, options=options)

    def _set_aside_corrupt(self) -> dict[int, str]:
        """Move every step that fails its digest to ``corrupt/``; returns {step: reason}."""
        steps = _steps(self.directory)
        if steps and not any((self.directory / str(s) / DIGEST).exists() for s in steps):
            print(
                f"warning: the checkpoints in {self.directory} have no digests (saved before "
                "they were verified): restoring them unchecked",
                file=sys.stderr,
            )
            return {}
        bad = {}
        for step in steps:
            reason = problem(self.directory / str(step))
            if reason is None:
                continue
            bad[step] = reason
            target = self.directory / CORRUPT / str(step)
            if target.exists():
                shutil.rmtree(target)
            target.parent.mkdir(parents=True, exist_ok=True)
            (self.directory / str(step)).rename(target)
        good = [s for s in steps if s not in bad]
        for step, reason in bad.items():
            then = f"using checkpoint {good[0]}" if good else "no intact checkpoint is left"
            print(
                f"warning: checkpoint {step} in {self.directory} is corrupt ({reason}); moved "
                f"to {self.directory / CORRUPT / str(step)}; {then}",
                file=sys.stderr,
            )
        return bad

    def save(self, step: int, state) -> None:
        """Save ``state`` as ``step``, with its digest; an ``OSError`` naming the step's
        directory if storage fails (what was written of the step is removed)."""
        try:
            self._save(step, state)
        except Exception as exc:
            code = exc.errno if isinstance(exc, OSError) else None
            code = code or next((c for w, c in IO_FAILURES.items() if w in str(exc)), None)
            if code is None:
                raise
            if parallel.is_primary():
                self._discard(step)
            where = self.directory / str(step)
            raise OSError(code, os.strerror(code), str(where)) from exc

    def _discard(self, step: int) -> None:
        """Remove the parts of an unfinished save of ``step`` (it has no digest yet)."""
        parts = [p for p in self.directory.glob(f"{step}.*") if "tmp" in p.name]
        if not (self.directory / str(step) / DIGEST).exists():
            parts.append(self.directory / str(step))
        for part in parts:
            shutil.rmtree(part, ignore_errors=True)

    def _save(self, step: int, state) -> None:
        if step in self.manager.all_steps():  # a step of a run resumed from before it
            self.manager.delete(step)
        self.manager.save(step, args=ocp.args.StandardSave(state), force=True)
        self.manager.wait_until_finished()
        parallel.sync(f"checkpoint {step} saved")  # every process's shards are in place
        if not parallel.is_primary():
            return
        step_dir = self.directory / str(step)
        digest = {"step": step, "files": file_digest(step_dir)}
        tmp = step_dir / f"{DIGEST}.tmp"
        tmp.write_text(json.dumps(digest, indent=1))
        tmp.rename(step_dir / DIGEST)

    def latest(self) -> int | None:
        """The newest intact step (corrupt ones were set aside when the directory opened)."""
        return self.manager.latest_step()

    def restore(self, like):
        """The newest intact checkpoint, shaped like ``like`` (a state or its
        ``jax.eval_shape``): ``(step, state)``."""
        step = self.latest()
        if step is None:
            if self.skipped:
                reasons = "; ".join(f"step {s}: {r}" for s, r in self.skipped.items())
                raise CheckpointError(
                    f"no intact checkpoint in {self.directory} ({reasons}): start the run "
                    "again without --resume (or under a new --run name)"
                )
            raise FileNotFoundError("no checkpoint to resume from")
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, like)
        try:
            return step, self.manager.restore(step, args=ocp.args.StandardRestore(abstract))
        except (ValueError, TypeError, KeyError) as exc:  # intact files, another state layout
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise CheckpointError(
                f"checkpoint {step} in {self.directory} does not fit this run's training state "
                f"({reason}): was the run's config changed?"
            ) from None

    def close(self) -> None:
        self.manager.close()
