# JAX td3_her search space (mjx-reach tune): dynamic OffPolicyConfig fields only (batchable).
actor_lr: {low: 1.0e-5, high: 3.0e-3, log: true}
critic_lr: {low: 1.0e-5, high: 3.0e-3, log: true}
gamma: {choices: [0.9, 0.95, 0.98, 0.99]}
tau: {choices: [0.001, 0.005, 0.01, 0.02]}
exploration_noise: {low: 0.05, high: 0.5}
noise_correlation: {choices: [0.0, 0.5, 0.9]}
