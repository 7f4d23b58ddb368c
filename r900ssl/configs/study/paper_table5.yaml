# @package _global_
# Paper Tab. V at full scale: MoCo v3 on random-exploration frames with ResNet18 / ResNet50 / ViT-S / ViT-B
# (300K / 700K / 700K / 1.28M frames, lr 1e-5), BC-GMM, 20 rollouts. For a GPU cluster (docs/study.md).
name: paper_table5
target_task: stack_extended  # the paper's Paradigm II target task
image_size: 224  # px, both cameras
device: auto  # cuda when a GPU is visible
workers: 16  # simulation processes
pretrain:
  trainer: default  # the full-scale trainer config of r900ssl.pretrain
frames:
  episodes: 1280  # x 1000 frames = 1.28M frames (the ViT-B data size); smaller encoders take a prefix
  max_steps: 1000  # frames per episode
  image_size: 256  # px
encoders:
  moco_resnet18: {objective: moco_v3, arch: resnet18, data: random, experiment: moco_r18, max_frames: 300000}  # 300K frames
  moco_resnet50: {objective: moco_v3, arch: resnet50, data: random, experiment: moco_r50, max_frames: 700000}  # 700K frames
  moco_vit_small: {objective: moco_v3, arch: vit_small, data: random, experiment: moco_vits, max_frames: 700000}  # 700K frames
  moco_vit_base: {objective: moco_v3, arch: vit_base, data: random, experiment: moco_vitb, max_frames: 1280000}  # 1.28M frames
demos:
  episodes: 200  # the paper's 200 demonstrations
  heldout: 20  # held-out demonstrations for PE
policies:
  moco_resnet18_bc_gmm: {policy: bc_gmm, encoder: moco_resnet18, steps: 50000}  # paper: 50,000 iterations
  moco_resnet50_bc_gmm: {policy: bc_gmm, encoder: moco_resnet50, steps: 50000}
  moco_vit_small_bc_gmm: {policy: bc_gmm, encoder: moco_vit_small, steps: 50000}
  moco_vit_base_bc_gmm: {policy: bc_gmm, encoder: moco_vit_base, steps: 50000}
eval:
  rollouts: 20  # the paper's 20 trials
