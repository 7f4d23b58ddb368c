# @package _global_
# trainer=cpu_smoke with a full-size ResNet: one block a stage, channels 16-128, 64 px (r900ssl/configs/encoder/resnet_tiny.yaml).
defaults:
  - none
  - _self_

encoder: {name: resnet_tiny, image_size: 64, pretrained: null}  # the CPU stand-in
