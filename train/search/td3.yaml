# JAX TD3 search space (mjx-reach tune and the study): RL-Zoo's sample_td3_params ranges for
# the dynamic fields (one learning rate for actor and critic, as SB2's; batch_size, buffer_size,
# train_freq and net_arch stay at the cell's values; the noise is Gaussian).
actor_lr: {low: 1.0e-5, high: 1.0, log: true}
critic_lr: {same_as: actor_lr}
gamma: {choices: [0.9, 0.95, 0.98, 0.99, 0.995, 0.999, 0.9999]}
exploration_noise: {low: 0.0, high: 1.0}
