# S1: random grasps (subtask i) until enough successes (paper Sec. IV-A; Tab. II: 118 / 2365).
name: S1  # stage symbol (episode attrs, Tab. II row)
subtask: grasp  # grasp (subtask i) | full (grasp + stack)
collector: random_grasp  # blind pick at a random (x, y) outside the red cube's 3 cm zone
target_successes: ${budget.random_successes}  # stop after this many successes (D_1 = the first 50)
max_episodes: ${budget.max_episodes}  # ... or after this many episodes
seed_base: 1000000  # episode k uses seed seed_base + k
max_steps: 60  # control steps an episode may take
train_on: []  # random actions: nothing to train
compose:  # D_1: the first `take` successes
  - {from: S1, take: "${budget.take}"}
