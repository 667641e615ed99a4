# JAX PPO search space (mjx-reach tune). Dynamic PPOConfig fields only, so `--batch N` trials
# train in one compiled program. `name: {low, high[, log]}` or `name: {choices: [...]}`.
learning_rate: {low: 1.0e-5, high: 3.0e-3, log: true}
gamma: {choices: [0.9, 0.95, 0.98, 0.99, 0.995]}
gae_lambda: {choices: [0.8, 0.9, 0.95, 0.98, 1.0]}
clip_eps: {choices: [0.1, 0.2, 0.3]}
ent_coef: {low: 1.0e-8, high: 0.01, log: true}
vf_coef: {low: 0.2, high: 1.0}
max_grad_norm: {choices: [0.3, 0.5, 1.0, 2.0]}
