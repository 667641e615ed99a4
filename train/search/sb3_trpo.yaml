# sb3-contrib TRPO search space (mjx-reach tune).
learning_rate: {low: 1.0e-5, high: 1.0e-2, log: true}
n_steps: {choices: [32, 64, 128, 256, 512]}
batch_size: {choices: [32, 64, 128, 256]}
gamma: {choices: [0.9, 0.95, 0.98, 0.99, 0.995]}
gae_lambda: {choices: [0.8, 0.9, 0.95, 1.0]}
target_kl: {choices: [0.1, 0.05, 0.03, 0.02, 0.01, 0.005]}
n_critic_updates: {choices: [5, 10, 20]}
cg_damping: {choices: [0.5, 0.2, 0.1, 0.05, 0.01]}
log_std_init: {low: -3.0, high: 0.5}
hidden: {choices: ["64,64", "128,128", "256,256"]}
activation: {choices: [tanh, relu]}
