# JAX TRPO search space (mjx-reach tune and the study): RL-Zoo's (SB2) sample_trpo_params ranges
# for the dynamic TRPOConfig fields (timesteps_per_batch stays at the cell's value; the value
# function's learning rate takes RL-Zoo's learning-rate range).
learning_rate: {low: 1.0e-5, high: 1.0, log: true}
gamma: {choices: [0.9, 0.95, 0.98, 0.99, 0.995, 0.999, 0.9999]}
gae_lambda: {choices: [0.8, 0.9, 0.92, 0.95, 0.98, 0.99, 1.0]}
max_kl: {choices: [0.1, 0.05, 0.03, 0.02, 0.01, 0.005, 0.001]}
cg_damping: {choices: [0.5, 0.2, 0.1, 0.05, 0.01]}
