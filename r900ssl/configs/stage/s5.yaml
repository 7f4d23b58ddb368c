# S5: pi_5 trained on D_4 collects the complete task; D_5 := D_4' U D_5 (Tab. II: 81 / 571).
name: S5  # stage symbol
subtask: full  # the complete task
collector: policy  # pi_5 drives the arm
target_successes: ${budget.successes}  # stop after this many successes
max_episodes: ${budget.max_episodes}  # ... or after this many episodes
seed_base: 5000000  # episode k uses seed seed_base + k
max_steps: 150  # control steps an episode may take
train_on:
  - {dataset: S4}
compose:
  - {from: S5, take: "${budget.take}"}
  - {from: S4, take: "${budget.take}", select: eq1}
