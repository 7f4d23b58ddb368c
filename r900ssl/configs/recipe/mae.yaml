# @package _global_
# MAE main_pretrain.py / PRETRAIN.md: 800 epochs, batch 4096, AdamW betas (0.9, 0.95), wd 0.05, 40 warm-up epochs,
# mask 0.75, normalised-pixel loss; learning rate 1e-5 as R900.
defaults:
  - moco_vit
  - _self_

recipe:
  epochs: 800  # original recipe's epochs
  betas: [0.9, 0.95]  # MAE's AdamW betas
  weight_decay: 0.05  # original weight decay
