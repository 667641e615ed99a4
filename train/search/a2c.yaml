# JAX A2C search space (mjx-reach tune). Dynamic A2CConfig fields only, so `--batch N` trials
# train in one compiled program. `name: {low, high[, log]}` or `name: {choices: [...]}`.
learning_rate: {low: 1.0e-5, high: 1.0e-2, log: true}
gamma: {choices: [0.9, 0.95, 0.98, 0.99, 0.995]}
gae_lambda: {choices: [0.8, 0.9, 0.95, 1.0]}
ent_coef: {low: 1.0e-8, high: 0.01, log: true}
vf_coef: {low: 0.1, high: 1.0}
max_grad_norm: {choices: [0.3, 0.5, 1.0, 2.0, 5.0]}
init_log_std: {low: -3.0, high: 0.0}
