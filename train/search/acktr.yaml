# JAX ACKTR search space (mjx-reach tune and the study): RL-Zoo's (SB2) sample_acktr_params
# ranges for the dynamic ACKTRConfig fields (n_steps and lr_schedule stay at the cell's values).
learning_rate: {low: 1.0e-5, high: 1.0, log: true}
gamma: {choices: [0.9, 0.95, 0.98, 0.99, 0.995, 0.999, 0.9999]}
ent_coef: {low: 1.0e-8, high: 0.1, log: true}
vf_coef: {low: 0.0, high: 1.0}
