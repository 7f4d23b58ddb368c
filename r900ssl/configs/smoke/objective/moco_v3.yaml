# @package _global_
# MoCo v3 at CPU-smoke size: the paper's moco_v3.yaml with narrow projector and predictor MLPs.
objective:
  hidden_dim: 64  # MLP hidden width (paper: 4096)
  out_dim: 32  # projector / predictor output (paper: 256)
