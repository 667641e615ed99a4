# JAX TRPO search space (mjx-reach tune). Dynamic TRPOConfig fields only, so `--batch N` trials
# train in one compiled program. `name: {low, high[, log]}` or `name: {choices: [...]}`.
learning_rate: {low: 1.0e-4, high: 1.0e-2, log: true}
gamma: {choices: [0.9, 0.95, 0.98, 0.99, 0.995]}
gae_lambda: {choices: [0.8, 0.9, 0.95, 0.98, 1.0]}
max_kl: {choices: [0.1, 0.05, 0.03, 0.02, 0.01, 0.005]}
cg_damping: {choices: [0.5, 0.2, 0.1, 0.05, 0.01]}
init_log_std: {low: -3.0, high: 0.0}
