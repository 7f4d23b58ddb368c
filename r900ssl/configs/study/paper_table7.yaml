# @package _global_
# Paper Tab. VII at full scale: MoCo v3 ViT-S + BC-GMM vs end-to-end BC-GMM (ResNet18 from scratch) vs
# Diffusion Policy (CNN hybrid, 2 obs steps, horizon 16, 8 executed), with measured GPU-hours priced at
# cost.gpu_usd_per_h ($3 default). For a GPU cluster (docs/study.md).
name: paper_table7
target_task: stack_extended  # the paper's Paradigm II target task
image_size: 224  # px, both cameras
device: auto  # cuda when a GPU is visible
workers: 16  # simulation processes
pretrain:
  trainer: default  # the full-scale trainer config of r900ssl.pretrain
frames:
  episodes: 700  # x 1000 frames = 700K frames (ViT-S data size)
  max_steps: 1000  # frames per episode
  image_size: 256  # px
encoders:
  moco_vit_small: {objective: moco_v3, arch: vit_small, data: random, experiment: moco_vits}  # MoCo ViT-S (Random)
demos:
  episodes: 200  # the paper's 200 demonstrations
  heldout: 20  # held-out demonstrations for PE
policies:
  moco_vit_small_bc_gmm: {policy: bc_gmm, encoder: moco_vit_small, steps: 50000}  # frozen MoCo ViT-S + BC-GMM
  bc_end_to_end: {policy: bc_gmm, encoder: end_to_end, arch: resnet18, steps: 50000}  # BC: ResNet18 from scratch
  diffusion_policy: {policy: diffusion, encoder: end_to_end, arch: resnet18}  # DP with its own defaults
eval:
  rollouts: 20  # the paper's 20 trials
