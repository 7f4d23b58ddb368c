# S3^{1,2}E: as S3^{1,2} but D_1's episodes chosen with an enforced even distribution (Tab. II: 18 / 100).
name: S3_12E  # stage symbol
subtask: grasp  # subtask i
collector: policy  # pi_3^{1,2}E drives the arm
target_successes: null  # fixed-size stage: run `max_episodes` trials
max_episodes: ${budget.trials}  # episodes (paper: 100)
seed_base: 3000000  # shared by the three S3 variants: the same cube starts
max_steps: 60  # control steps an episode may take
train_on:  # 50 of D_2, then 50 of D_1 by greedy max-dispersion (balance.select_even)
  - {from: S2, take: "${budget.take}"}
  - {from: S1, take: "${budget.take}", select: even}
compose:
  - {from: S3_12E}
