"""Training system: CLI, configs, trainers (one module per algorithm), checkpoints, export.

Importing it turns off JAX's asynchronous dispatch on the CPU backend (read once, when the CPU
client starts): with it on, a computation now and then never completes and the run waits
forever in ``block_until_ready`` (jax-ml/jax#25861; seen here on 2 cores at a training run's
first sync). Training dispatches whole jitted chunks, so running them inline costs nothing.
The other CPU hang seen here, in ``init``, is avoided by ``train.common.init_batch``.
"""

import jax

jax.config.update("jax_cpu_enable_async_dispatch", False)
