# @package _global_
# trainer=cpu_smoke with a full-size ViT: timm's vit_tiny cut to 4 blocks, 64 px (r900ssl/configs/encoder/vit_tiny.yaml).
defaults:
  - none
  - _self_

encoder: {name: vit_tiny, image_size: 64, pretrained: null}  # the CPU stand-in
