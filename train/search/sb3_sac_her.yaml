# SB3 sac_her search space (mjx-reach tune).
learning_rate: {low: 1.0e-5, high: 3.0e-3, log: true}
batch_size: {choices: [64, 128, 256, 512]}
gamma: {choices: [0.9, 0.95, 0.98, 0.99]}
tau: {choices: [0.001, 0.005, 0.01, 0.02]}
train_freq: {choices: [1, 4, 8, 16]}
gradient_steps: {choices: [1, 4, 8]}
learning_starts: {choices: [100, 1000, 5000]}
hidden: {choices: ["64,64", "256,256", "400,300"]}
n_sampled_goal: {choices: [1, 2, 4, 8]}
