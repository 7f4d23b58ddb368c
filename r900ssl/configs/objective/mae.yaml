# MAE: He et al., "Masked Autoencoders Are Scalable Vision Learners", CVPR 2022 (R900 Eq. 2). ViT encoders only.
# Keys and types: r900ssl.objectives.mae (its config class, stored as objective/mae_schema; an unknown key fails here).
defaults:
  - mae_schema
  - _self_

name: mae                 # registry name in r900ssl.objectives.OBJECTIVES; the views recipe is "mae" (1 view)
mask_ratio: 0.75          # fraction of patches removed per image (MAE Sec. 4.1: 75 %, so 25 % are encoded)
norm_pix_loss: true       # target = each patch normalised by its own mean/std (MAE Tab. 1d, the released default)
decoder_dim: 512          # decoder width (MAE Tab. 1b; CPU smoke: 32)
decoder_depth: 8          # decoder blocks (MAE Tab. 1a; CPU smoke: 1)
decoder_heads: 16         # decoder attention heads (MAE models_mae.py; CPU smoke: 4)
decoder_mlp_ratio: 4.0    # decoder MLP hidden size / width (standard ViT block)
fixed_pos_embed: true     # frozen 2-D sin-cos position embedding in the encoder, as MAE's ViT
keep_weights: false       # true: freeze the position embedding as loaded (continued pre-training) instead of sin-cos
