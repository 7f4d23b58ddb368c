# @package _global_
# MAE at CPU-smoke size (for the tiny ViT encoder): the paper's mae.yaml with a one-block 32-d decoder.
objective:
  decoder_dim: 32  # decoder width (paper: 512)
  decoder_depth: 1  # decoder blocks (paper: 8)
  decoder_heads: 4  # decoder heads (paper: 16)
