"""Orbax checkpoints of the whole (seed-batched) training state, for ``--resume``."""

from __future__ import annotations

from pathlib import Path

import jax
import orbax.checkpoint as ocp


class Checkpointer:
    """Synchronous saves (a killed run keeps its last complete checkpoint), two kept."""

    def __init__(self, directory: Path):
        options = ocp.CheckpointManagerOptions(max_to_keep=2, enable_async_checkpointing=False)
        self.manager = ocp.CheckpointManager(Path(directory).resolve(), options=options)

    def save(self, step: int, state) -> None:
        self.manager.save(step, args=ocp.args.StandardSave(state), force=True)
        self.manager.wait_until_finished()

    def latest(self) -> int | None:
        return self.manager.latest_step()

    def restore(self, like):
        """The latest checkpoint, shaped like ``like`` (a state or its ``jax.eval_shape``)."""
        step = self.latest()
        if step is None:
            raise FileNotFoundError("no checkpoint to resume from")
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, like)
        return step, self.manager.restore(step, args=ocp.args.StandardRestore(abstract))

    def close(self) -> None:
        self.manager.close()
