# @package _global_
# DINO README ResNet-50 run: SGD, wd 1e-4 constant, global crops (0.14, 1), local crops (0.05, 0.14); main_dino.py
# defaults otherwise (100 epochs, batch 1024, clip 3.0); learning rate 1e-5 as R900.
defaults:
  - dino_vit
  - _self_

recipe:
  optimizer: sgd  # original optimiser
  smoke_lr: 3.0e-2  # trainer=cpu_smoke only
  weight_decay: 1.0e-4  # original weight decay
  weight_decay_end: 1.0e-4  # constant (the cosine from 1e-4 to 1e-4)
encoder:
  drop_path_rate: 0.0  # no stochastic depth in the ResNet run
views:
  global_scale: [0.14, 1.0]  # DINO README --global_crops_scale for ResNet-50
  local_scale: [0.05, 0.14]  # DINO README --local_crops_scale for ResNet-50
