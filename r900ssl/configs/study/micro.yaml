# @package _global_
# The smallest study that exercises every step (the wiring test; its numbers mean nothing).
name: micro
target_task: stack_two_layer  # short episodes
image_size: 64  # px
workers: 1  # one simulation process
frames:
  episodes: 2  # planar-pushing episodes
  max_steps: 20  # frames per episode
  image_size: 64  # px
encoders:
  moco_vit_tiny:
    objective: moco_v3  # MoCo v3
    arch: vit_tiny  # tiny ViT
    stands_for: vit_small  # fills the ViT-S cells
    data: random  # random-exploration frames
    experiment: moco_vits  # objective settings
    steps: 3  # pre-training steps
    overrides: []  # none
demos:
  episodes: 3  # demonstrations
  heldout: 1  # held-out demonstration for PE
policies:
  moco_vit_tiny_bc_gmm:
    policy: bc_gmm  # BC-GMM head
    config: bc_gmm_tiny  # r900ssl/configs/policy/bc_gmm_tiny.yaml: small MLP
    encoder: moco_vit_tiny  # frozen encoder
    steps: 5  # BC iterations
    overrides: []  # none
eval:
  rollouts: 2  # rollouts
saliency:
  frames: 2  # frames in the grid
