# @package _global_
# BYOL on the CPU-sized ViT (a cell: recipe, encoder, objective, frames).
defaults:
  - override /recipe: my_byol
  - override /encoder: vit_tiny
  - override /objective: my_byol

name: my_byol_vitt  # run name (run_dir, wandb)
frames:
  num_frames: 700000  # frames the recipe's epochs count over
