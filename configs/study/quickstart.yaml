# @package _global_
# The whole study in minutes on 2 CPU cores: tiny encoders, a few hundred steps, a few dozen demos.
# Tuned so that a trained policy still succeeds sometimes (docs/study.md lists what it measured).
name: quickstart
target_task: stack_two_layer  # the two-layer task (paper Paradigm I), short enough to learn from ~40 demos
image_size: 64  # px, both cameras: vit_tiny / resnet_tiny work at 64 px
frames:
  episodes: 16  # planar-pushing episodes (x max_steps frames)
  max_steps: 100  # frames per pushing episode
  image_size: 64  # px of the pushing video
encoders:
  moco_vit_tiny:
    objective: moco  # MoCo v3, the paper's best objective on random frames
    arch: vit_tiny  # 4-block ViT, patch 8, 64 px
    stands_for: vit_small  # fills the paper's ViT-S cells (noted in the report)
    data: random  # pre-trained on the random-exploration frames above
    experiment: moco_vits  # r900ssl.pretrain experiment whose objective settings we start from
    steps: 300  # pre-training steps
    overrides: []  # extra r900ssl.pretrain overrides for this encoder
demos:
  episodes: 40  # scripted-expert demonstrations for BC
  heldout: 5  # held-out demonstrations for PE
policies:
  moco_vit_tiny_bc_gmm:
    policy: bc_gmm  # the paper's BC with a 5-mode Gaussian mixture
    config: bc_gmm_tiny  # configs/policy/bc_gmm_tiny.yaml: 256-256 MLP, lr 1e-3 (a CPU-sized BC-GMM)
    encoder: moco_vit_tiny  # frozen, features cached once
    steps: 3000  # BC iterations (paper: 50,000)
    overrides: []  # extra r900ssl.train_policy overrides
eval:
  rollouts: 20  # the paper's number of trials
saliency:
  frames: 4  # frames in the saliency grid
