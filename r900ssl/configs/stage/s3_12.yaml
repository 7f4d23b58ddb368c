# S3^{1,2}: pi_3 trained on the composed D_2 (50 of D_1 by Eq. 1 + 50 of D_2) collects (Tab. II: 14 / 100).
name: S3_12  # stage symbol
subtask: grasp  # subtask i
collector: policy  # pi_3^{1,2} drives the arm
target_successes: null  # fixed-size stage: run `max_episodes` trials
max_episodes: ${budget.trials}  # episodes (paper: 100)
seed_base: 3000000  # shared by the three S3 variants: the same cube starts, a paired comparison
max_steps: 60  # control steps an episode may take
train_on:
  - {dataset: S2}
compose:
  - {from: S3_12}
