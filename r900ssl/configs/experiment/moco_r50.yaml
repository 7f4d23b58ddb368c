# @package _global_
# MoCo v3 ResNet-50 on 700,000 random-exploration frames (R900 Sec. IV-C); recipe: r900ssl/configs/recipe/moco_resnet.yaml.
defaults:
  - override /recipe: moco_resnet
  - override /encoder: resnet50
  - override /objective: moco_v3

name: moco_r50  # run name (run_dir, wandb)
frames:
  num_frames: 700000  # R900 Sec. IV-C: frames for ResNet-50
