# DINO: Caron et al., "Emerging Properties in Self-Supervised Vision Transformers", ICCV 2021 (R900 Eq. 4).
# Defaults of main_dino.py (ViT-S/16). Weight decay 0.04 -> 0.4 cosine and clip 3.0 are trainer settings.
# Keys and types: r900ssl.objectives.dino (its config class, stored as objective/dino_schema; an unknown key fails here).
defaults:
  - dino_schema
  - _self_

name: dino                      # registry name in r900ssl.objectives.OBJECTIVES; the views recipe is "dino" (2 global + local crops)
out_dim: 65536                  # DINO head output dimension K (--out_dim; CPU smoke: 64)
hidden_dim: 2048                # DINO head MLP hidden width (CPU smoke: 64)
bottleneck_dim: 256             # DINO head bottleneck before the weight-normed last layer (CPU smoke: 16)
head_layers: 3                  # DINO head MLP depth
use_bn_in_head: false           # BatchNorm in the head MLP (--use_bn_in_head)
norm_last_layer: true           # fix the weight-norm magnitude of the last layer at 1 (--norm_last_layer)
student_temp: 0.1               # student softmax temperature tau_s
teacher_temp: 0.04              # teacher softmax temperature tau_t after warm-up (--teacher_temp)
warmup_teacher_temp: 0.04       # teacher temperature at step 0 (--warmup_teacher_temp)
warmup_teacher_temp_steps: 0    # linear warm-up length in steps (--warmup_teacher_temp_epochs 0; README: 30 epochs for 0.07)
center_momentum: 0.9            # EMA momentum of the teacher-output centre
momentum_teacher: 0.996         # base teacher EMA momentum, raised to 1 by a per-step cosine (--momentum_teacher)
freeze_last_layer_steps: 1251   # steps without last-layer updates (--freeze_last_layer 1 epoch = 1.28M/1024 steps)
