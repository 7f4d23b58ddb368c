# @package _global_
# Paradigm I at the size the test suite and the quickstart afford on 2 CPU cores:
#   python -m r900ssl.collect +scale=test +stage=s1 output=runs/boot
# The start region is narrowed (green within 1 mm of the plate centre, red fixed) so that 30 random
# successes teach where to grasp; what this scale checks is the bootstrapping loop, not finding a cube
# anywhere (cpu_paradigm1 does that in the full workspace). Measured over training seeds: docs/findings.md.
sim:
  image_size: 48  # px, both cameras
  green_region: [0, 0, 0.001]  # green starts within 1 mm of the plate centre
  red_start: [-0.04, -0.04]  # red fixed
  random_sample_half: 0.02  # random pick-ups over the central 4 cm x 4 cm
budget:
  random_successes: 30  # S1 stops after 30 successes
  take: 30  # pi_2 trains on those 30
  successes: 1000  # a policy stage stops on its episode cap instead (stage.max_episodes)
policy:
  kwargs:
    encoder: {freeze: true}  # frozen random-init ResNet-tiny: features cached once
    hidden_dims: [128, 128]  # small GMM head
    feature_norm: true  # standardised frozen features
    proprio_noise: [0.001, 0.001, 0.001, 0.0, 0.01]  # training noise on the proprio: 1 mm, none on yaw, 0.01 opening
    eval_sampling: mode  # deterministic mixture mode
    mean_activation: none  # unbounded mixture means
  trainer:
    max_steps: 6000  # BC iterations
    lr: 1.0e-3  # learning rate
