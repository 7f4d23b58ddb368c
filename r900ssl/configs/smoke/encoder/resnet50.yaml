# @package _global_
# trainer=cpu_smoke with ResNet-50: the same stand-in as ResNet-18.
defaults:
  - resnet18
