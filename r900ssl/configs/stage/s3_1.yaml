# S3^{1}: pi_3 trained on 100 episodes of D_1 only (random actions alone) (Tab. II: 12 / 100).
name: S3_1  # stage symbol
subtask: grasp  # subtask i
collector: policy  # pi_3^{1} drives the arm
target_successes: null  # fixed-size stage: run `max_episodes` trials
max_episodes: ${budget.trials}  # episodes (paper: 100)
seed_base: 3000000  # shared by the three S3 variants: the same cube starts
max_steps: 60  # control steps an episode may take
train_on:  # 100 successes of S1 (S1 must have collected them: budget.random_successes)
  - {from: S1, take: "${budget.random_successes}", require: "${budget.random_successes}"}
compose:
  - {from: S3_1}
