# @package _global_
# MoCo v3 main_moco.py ResNet defaults: 100 epochs, batch 4096, LARS, wd 1e-6, 10 warm-up epochs, momentum 0.99
# (cosine), tau 1.0; learning rate 1e-5 as R900.
defaults:
  - moco_vit
  - _self_

recipe:
  epochs: 100  # original recipe's epochs
  warmup_epochs: 10  # linear warm-up epochs
  optimizer: lars  # original optimiser
  smoke_lr: 1.0  # trainer=cpu_smoke only (LARS scales the step by the trust ratio)
  weight_decay: 1.0e-6  # original weight decay
