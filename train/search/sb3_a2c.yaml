# SB3 A2C search space (mjx-reach tune): SB3 keyword names and train.sb3.SB3Config fields.
learning_rate: {low: 1.0e-5, high: 1.0e-2, log: true}
n_steps: {choices: [5, 8, 16, 32, 64]}
gamma: {choices: [0.9, 0.95, 0.98, 0.99, 0.995]}
gae_lambda: {choices: [0.8, 0.9, 0.95, 1.0]}
ent_coef: {low: 1.0e-8, high: 0.1, log: true}
vf_coef: {low: 0.0, high: 1.0}
max_grad_norm: {choices: [0.3, 0.5, 1.0, 2.0, 5.0]}
normalize_advantage: {choices: [false, true]}
log_std_init: {low: -3.0, high: 0.5}
hidden: {choices: ["64,64", "128,128", "256,256"]}
activation: {choices: [tanh, relu]}
