# @package _global_
# DINO at CPU-smoke size: a small head, a short last-layer freeze and local crops that fit 64-px frames.
objective:
  out_dim: 64  # head output dimension K (paper: 65536)
  hidden_dim: 64  # head hidden width (paper: 2048)
  bottleneck_dim: 16  # head bottleneck (paper: 256)
  freeze_last_layer_steps: 2  # steps without last-layer updates (paper: one epoch)
views:
  n_local: 2  # local crops (paper: 8)
  local_size: 32  # px of the local crops (64-px global crops)
