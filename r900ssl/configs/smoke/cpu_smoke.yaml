# @package _global_
# What trainer=cpu_smoke changes outside the trainer node (pretrain.yaml selects this file by the trainer choice,
# after the recipe, so these values win over the recipe's; the experiment cell and the command line come later).
defaults:
  - optional encoder: ${encoder}  # smoke/encoder/<encoder>.yaml: the CPU stand-in of a full-size encoder
  - optional objective: ${objective}  # smoke/objective/<objective>.yaml: the objective at CPU size (none: as configured)

frames:
  synthetic: true  # in-memory frames when no shards are given
  synthetic_frames: 256  # distinct synthetic frames
  synthetic_size: 64  # px
logger:
  wandb:
    mode: disabled  # no wandb files for a smoke run (logger.wandb.mode=offline to get them)
