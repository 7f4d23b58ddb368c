# S6^{4,5}: pi_6 trained on the composed D_5 (50 of D_4 by Eq. 1 + 50 of D_5) (Tab. II: 44 / 203).
name: S6_45  # stage symbol
subtask: full  # the complete task
collector: policy  # pi_6^{4,5} drives the arm
target_successes: null  # fixed-size stage
max_episodes: ${budget.trials_full}  # episodes (paper: ~204)
seed_base: 6000000  # shared by the three S6 variants: the same cube starts
max_steps: 150  # control steps an episode may take
train_on:
  - {dataset: S5}
compose:
  - {from: S6_45}
