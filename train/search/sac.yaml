# JAX SAC search space (mjx-reach tune and the study): RL-Zoo's sample_sac_params ranges for the
# dynamic fields (one learning rate for actor, critic and temperature, as SB2's; batch_size,
# buffer_size, learning_starts, train_freq and net_arch stay at the cell's values; the entropy
# coefficient is learnt from 1.0, SB2's 'auto').
actor_lr: {low: 1.0e-5, high: 1.0, log: true}
critic_lr: {same_as: actor_lr}
alpha_lr: {same_as: actor_lr}
gamma: {choices: [0.9, 0.95, 0.98, 0.99, 0.995, 0.999, 0.9999]}
tau: {choices: [0.001, 0.005, 0.01, 0.02, 0.05, 0.08]}
