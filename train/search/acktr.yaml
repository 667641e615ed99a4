# JAX ACKTR search space (mjx-reach tune). Dynamic ACKTRConfig fields only, so `--batch N`
# trials train in one compiled program. `name: {low, high[, log]}` or `name: {choices: [...]}`.
learning_rate: {low: 0.01, high: 1.0, log: true}
gamma: {choices: [0.9, 0.95, 0.98, 0.99, 0.995]}
gae_lambda: {choices: [0.8, 0.9, 0.95, 1.0]}
max_kl: {choices: [0.03, 0.01, 0.003, 0.001, 0.0003]}
damping: {choices: [0.1, 0.03, 0.01, 0.003, 0.001]}
vf_coef: {low: 0.1, high: 1.0}
ent_coef: {low: 1.0e-8, high: 0.01, log: true}
init_log_std: {low: -3.0, high: 0.0}
