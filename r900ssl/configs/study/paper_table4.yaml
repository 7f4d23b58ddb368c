# @package _global_
# Paper Tab. IV at full scale: MAE / MoCo v3 / DINO on ViT-S/16, pre-trained on 700K random-exploration
# frames (lr 1e-5), BC-GMM on 200 demonstrations for 50,000 iterations, 20 rollouts each. For a GPU
# cluster: python -m r900ssl.study +study=paper_table4 hydra/launcher=slurm --multirun (docs/study.md).
# ImageNet columns run only with local weights: imagenet_weights.{mae,moco_v3,dino}=/path/to/checkpoint.
name: paper_table4
target_task: stack_extended  # the paper's Paradigm II target task
image_size: 224  # px, both cameras (ViT-S/16 input)
device: auto  # cuda when a GPU is visible
workers: 16  # simulation processes
pretrain:
  trainer: default  # the full-scale trainer config of r900ssl.pretrain
frames:
  episodes: 700  # planar-pushing episodes x 1000 frames = 700K frames (paper Sec. IV-C: ViT-S data size)
  max_steps: 1000  # frames per episode
  image_size: 256  # px, sharded at 256 and cropped to 224 by the augmentations
encoders:
  mae_vit_small: {objective: mae, arch: vit_small, data: random, experiment: mae_vits, steps: null, overrides: []}  # MAE ViT-S (Random)
  moco_vit_small: {objective: moco_v3, arch: vit_small, data: random, experiment: moco_vits, steps: null, overrides: []}  # MoCo ViT-S (Random)
  dino_vit_small: {objective: dino, arch: vit_small, data: random, experiment: dino_vits, steps: null, overrides: []}  # DINO ViT-S (Random)
  # ImageNet weights from imagenet_weights.<objective>; kwargs rebuild the released architecture exactly
  mae_vit_small_imagenet: {objective: mae, arch: vit_small, data: imagenet, kwargs: {num_heads: 6}}  # MVP's MAE ViT-S: 6 heads
  moco_vit_small_imagenet: {objective: moco_v3, arch: vit_small, data: imagenet, kwargs: {num_heads: 12}}  # MoCo v3 ViT-S: 12 heads
  dino_vit_small_imagenet: {objective: dino, arch: vit_small, data: imagenet, kwargs: {num_heads: 6}}  # DINO ViT-S/16: 6 heads
demos:
  episodes: 200  # the paper's 200 demonstrations
  heldout: 20  # held-out demonstrations for PE
policies:
  mae_vit_small_bc_gmm: {policy: bc_gmm, encoder: mae_vit_small, steps: 50000}  # paper: 50,000 iterations
  moco_vit_small_bc_gmm: {policy: bc_gmm, encoder: moco_vit_small, steps: 50000}
  dino_vit_small_bc_gmm: {policy: bc_gmm, encoder: dino_vit_small, steps: 50000}
  mae_vit_small_imagenet_bc_gmm: {policy: bc_gmm, encoder: mae_vit_small_imagenet, steps: 50000}
  moco_vit_small_imagenet_bc_gmm: {policy: bc_gmm, encoder: moco_vit_small_imagenet, steps: 50000}
  dino_vit_small_imagenet_bc_gmm: {policy: bc_gmm, encoder: dino_vit_small_imagenet, steps: 50000}
eval:
  rollouts: 20  # the paper's 20 trials
