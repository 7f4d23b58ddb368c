# S2: pi_2 trained on D_1 collects; D_2 := D_1' U D_2 with D_1' chosen by Eq. 1 (Tab. II: 210 / 1750).
name: S2  # stage symbol
subtask: grasp  # subtask i
collector: policy  # pi_2 drives the arm
target_successes: ${budget.successes}  # stop after this many successes
max_episodes: ${budget.max_episodes}  # ... or after this many episodes
seed_base: 2000000  # episode k uses seed seed_base + k
max_steps: 60  # control steps an episode may take
train_on:  # pi_2's training set: D_1
  - {dataset: S1}
compose:  # Eq. 2: D_2 (its first `take`) plus `take` of D_1 chosen by Eq. 1 against them
  - {from: S2, take: "${budget.take}"}
  - {from: S1, take: "${budget.take}", select: eq1}
