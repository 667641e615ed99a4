"""mjx-reach: the WidowX MKII reaching task for GPU-vectorised RL.

``mjx_reach.make(name, **options)`` returns the JAX env; importing the package also registers
the Gymnasium forms (``gymnasium.make("mjx_reach/WidowxReach-Fixed-v0", backend=...)``).
"""

from mjx_reach.registry import ENVS, env_config, make
from mjx_reach.task import ReachConfig

__all__ = ["ENVS", "ReachConfig", "env_config", "make"]
