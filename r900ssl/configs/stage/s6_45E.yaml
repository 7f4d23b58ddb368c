# S6^{4,5}E: as S6^{4,5} with D_4's episodes chosen with an enforced even distribution (Tab. II: 45 / 204).
name: S6_45E  # stage symbol
subtask: full  # the complete task
collector: policy  # pi_6^{4,5}E drives the arm
target_successes: null  # fixed-size stage
max_episodes: ${budget.trials_full}  # episodes (paper: ~204)
seed_base: 6000000  # shared by the three S6 variants
max_steps: 150  # control steps an episode may take
train_on:
  - {from: S5, take: "${budget.take}"}
  - {from: S4, take: "${budget.take}", select: even}
compose:
  - {from: S6_45E}
