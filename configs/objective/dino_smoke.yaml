# DINO at CPU-smoke size: the paper's dino.yaml with a small head and a short last-layer freeze.
defaults:
  - dino
  - _self_

out_dim: 64                     # head output dimension K (paper: 65536)
hidden_dim: 64                  # head hidden width (paper: 2048)
bottleneck_dim: 16              # head bottleneck (paper: 256)
freeze_last_layer_steps: 2      # steps without last-layer updates (paper: one epoch)
