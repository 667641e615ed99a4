"""mjx-reach: the WidowX MKII reaching task for GPU-vectorised RL.

``mjx_reach.make(name, **options)`` returns the JAX env; importing the package also registers
the Gymnasium forms (``gymnasium.make("mjx_reach/WidowxReach-Fixed-v0", backend=...)``, MuJoCo C
or PyBullet). The evaluation's episode loops are in ``mjx_reach.episodes``, rendering in
``mjx_reach.render``.
"""

from mjx_reach.registry import ENVS, env_config, make
from mjx_reach.task import ReachConfig

__all__ = ["ENVS", "ReachConfig", "env_config", "make"]


def _register_gymnasium() -> None:
    """Register ``mjx_reach/<name>`` with every ReachConfig option and ``backend`` as kwargs."""
    import gymnasium

    for name, config in ENVS.items():
        env_id = f"mjx_reach/{name}"
        if env_id in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id,
            entry_point="mjx_reach.gym_env:make_env",
            max_episode_steps=config.episode_length,
            kwargs={"name": name, "backend": "mujoco", **config.to_dict()},
        )


_register_gymnasium()
