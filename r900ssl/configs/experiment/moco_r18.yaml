# @package _global_
# MoCo v3 ResNet-18 on 300,000 random-exploration frames (R900 Sec. IV-C); recipe: r900ssl/configs/recipe/moco_resnet.yaml.
defaults:
  - override /recipe: moco_resnet
  - override /encoder: resnet18
  - override /objective: moco_v3

name: moco_r18  # run name (run_dir, wandb)
frames:
  num_frames: 300000  # R900 Sec. IV-C: frames for ResNet-18
