# @package _global_
# trainer=cpu_smoke with ViT-B: the same stand-in as ViT-S.
defaults:
  - vit_small
