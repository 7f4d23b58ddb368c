# S6^{4}: pi_6 trained on 100 episodes of D_4 only (Tab. II: 58 / 205; Tab. I's pi_6^{4}).
name: S6_4  # stage symbol
subtask: full  # the complete task
collector: policy  # pi_6^{4} drives the arm
target_successes: null  # fixed-size stage
max_episodes: ${budget.trials_full}  # episodes (paper: ~205)
seed_base: 6000000  # shared by the three S6 variants
max_steps: 150  # control steps an episode may take
train_on:  # 100 stacks of S4 (S4 must have collected them: budget.random_successes)
  - {from: S4, take: "${budget.random_successes}", require: "${budget.random_successes}"}
compose:
  - {from: S6_4}
