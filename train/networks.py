"""Small MLPs shared by every trainer, with layer names the export maps one-to-one.

Layers are named ``hidden_0``, ``hidden_1``, …, ``output`` so ``train.export`` writes them as
the NumPy shim reads them (``hardware.policy``).
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from hardware.policy import ACTIVATIONS
from hardware.validation import Rule, one_of
from mjx_reach.activations import jax_activation

HIDDEN_RULE = Rule(low=1, nonempty=True)
"""What a config's ``hidden`` (layer widths) accepts: one or more widths of at least 1."""
ACTIVATION_RULE = one_of(*ACTIVATIONS)
"""What a config's ``activation`` accepts."""


class MLP(nn.Module):
    """Dense layers with an activation between them; the output layer is linear."""

    hidden: Sequence[int]
    out: int
    activation: str = "tanh"  # a name of the one table, hardware.policy.ACTIVATIONS
    output_scale: float = 1.0  # init scale of the output layer (small for policy means)

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        act = jax_activation(self.activation)
        for i, width in enumerate(self.hidden):
            x = act(
                nn.Dense(
                    width, name=f"hidden_{i}", kernel_init=nn.initializers.orthogonal(jnp.sqrt(2.0))
                )(x)
            )
        init = nn.initializers.orthogonal(self.output_scale)
        return nn.Dense(self.out, name="output", kernel_init=init)(x)


def mlp_layers(params: dict) -> list[tuple[jax.Array, jax.Array]]:
    """(kernel, bias) pairs of an ``MLP``'s params in forward order, output last."""
    p = params["params"] if "params" in params else params
    n_hidden = sum(1 for k in p if k.startswith("hidden_"))
    names = [f"hidden_{i}" for i in range(n_hidden)] + ["output"]
    return [(p[n]["kernel"], p[n]["bias"]) for n in names]
