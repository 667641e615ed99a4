"""Training system: CLI, configs, trainers (one module per algorithm), checkpoints, export.

Importing it works around two XLA CPU hangs where a computation now and then never completes
and the run waits forever in ``block_until_ready`` (seen here on 2 cores, at a training run's
first sync and in ``init``; all pool threads idle, the caller waiting on a lost notification):
it turns off JAX's asynchronous dispatch on the CPU backend (jax-ml/jax#25861) and XLA's
multi-threaded Eigen intra-op pool (``--xla_cpu_multi_thread_eigen=false``, the fix reported
for the same wedge on vmapped graphs in PyAutoLabs/PyAutoFit#1528). Both are read once, when
the CPU client starts, and touch only the CPU backend. Their cost on 2 cores at
``train.offpolicy.CPU_SCALE``: TD3 4,431 -> 4,091 env-steps/s (-8 %), SAC unchanged
(docs/benchmarks.md); set ``XLA_FLAGS=--xla_cpu_multi_thread_eigen=true`` to take the risk.
"""

import os

import jax

if "xla_cpu_multi_thread_eigen" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (
        os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false"
    ).strip()
jax.config.update("jax_cpu_enable_async_dispatch", False)
