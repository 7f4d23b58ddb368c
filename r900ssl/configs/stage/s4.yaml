# S4: the best S3 policy grasps (subtask i), then a random drop-off (subtask ii) (Tab. II: 100 / 6663).
name: S4  # stage symbol
subtask: full  # the complete task: success = green stacked on red
collector: policy_then_random_drop  # best S3 policy, then RandomStackActor's random (x, y, z) release
policy_from: [S3_12, S3_12E, S3_1]  # the finished one with the highest collection success rate
target_successes: ${budget.random_successes}  # stop after this many stacks (paper: 100)
max_episodes: ${budget.max_episodes}  # ... or after this many episodes
seed_base: 4000000  # episode k uses seed seed_base + k
max_steps: 150  # control steps an episode may take
train_on: []  # uses an S3 policy as it is
compose:  # D_4: every stack S4 collected (pi_5 trains on it)
  - {from: S4}
