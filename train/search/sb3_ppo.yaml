# SB3 PPO search space (mjx-reach tune).
learning_rate: {low: 1.0e-5, high: 3.0e-3, log: true}
n_steps: {choices: [16, 32, 64, 128, 256, 512]}
batch_size: {choices: [32, 64, 128, 256]}
n_epochs: {choices: [1, 4, 10, 20]}
gamma: {choices: [0.9, 0.95, 0.98, 0.99, 0.995]}
gae_lambda: {choices: [0.8, 0.9, 0.95, 1.0]}
clip_range: {choices: [0.1, 0.2, 0.3]}
ent_coef: {low: 1.0e-8, high: 0.1, log: true}
vf_coef: {low: 0.0, high: 1.0}
log_std_init: {low: -3.0, high: 0.5}
hidden: {choices: ["64,64", "128,128", "256,256"]}
activation: {choices: [tanh, relu]}
