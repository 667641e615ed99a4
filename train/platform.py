"""The platform profile: which scale of bundled settings a run gets.

The bundled hyperparameters are sized for a GPU (thousands of parallel envs, large batches).
On a machine without an accelerator they would run for hours, so on the CPU platform each
bundled ``train/hparams/<algo>.yaml`` file's ``cpu`` section (same ``default`` / ``<env>``
layout) applies on top: fewer envs, smaller networks, a step budget that learns in minutes.
``auto`` (the default) picks ``cpu`` when JAX finds no GPU or TPU; ``--platform cpu|gpu``
forces either; the chosen one is recorded in the run's ``config.yaml``.
"""

from __future__ import annotations

PLATFORMS = ("auto", "cpu", "gpu")
CPU_SECTION = "cpu"


def detect() -> str:
    """``gpu`` when JAX's default backend is an accelerator, else ``cpu``."""
    import jax

    return "cpu" if jax.default_backend() == "cpu" else "gpu"


def resolve(choice: str) -> str:
    """``cpu`` or ``gpu`` for a ``--platform`` value (``auto`` detects)."""
    return detect() if choice == "auto" else choice


def banner(chosen: str, requested: str, algo: str, cpu_file: str | None) -> str:
    """The first line a training run prints: its platform profile and how to change it
    (``cpu_file``: the bundled hyperparameter file's name when it has a ``cpu`` section)."""
    how = "detected" if requested == "auto" else "forced by --platform"
    if chosen == "gpu":
        return f"platform: gpu ({how}): bundled settings at GPU scale; --platform cpu for CPU scale"
    if cpu_file:
        scale = f"{algo}'s bundled settings at CPU scale (the {CPU_SECTION} section of {cpu_file})"
    else:
        scale = f"{algo}'s bundled settings are CPU-sized already"
    return f"platform: cpu ({how}): {scale}; --platform gpu for the GPU scale"
