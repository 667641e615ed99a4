# JAX PPO search space (mjx-reach tune and the study): RL-Zoo's sample_ppo_params ranges for the
# dynamic PPOConfig fields, so `--batch N` trials train in one compiled program. The structural
# ones RL-Zoo also samples (n_steps, batch_size, n_epochs, net_arch) stay at the cell's values.
# `name: {low, high[, log]}` or `name: {choices: [...]}`.
learning_rate: {low: 1.0e-5, high: 1.0, log: true}
gamma: {choices: [0.9, 0.95, 0.98, 0.99, 0.995, 0.999, 0.9999]}
gae_lambda: {choices: [0.8, 0.9, 0.92, 0.95, 0.98, 0.99, 1.0]}
clip_eps: {choices: [0.1, 0.2, 0.3, 0.4]}
ent_coef: {low: 1.0e-8, high: 0.1, log: true}
vf_coef: {low: 0.0, high: 1.0}
max_grad_norm: {choices: [0.3, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 2.0, 5.0]}
init_log_std: {low: -4.0, high: 1.0}
