# MoCo v3: Chen, Xie & He, "An Empirical Study of Training Self-Supervised Vision Transformers", ICCV 2021
# (R900 Eq. 3; the objective of R900's best encoder). null = the paper's value for the encoder family.
# Keys and types: r900ssl.objectives.moco_v3 (its config class, stored as objective/moco_v3_schema; an unknown key fails here).
defaults:
  - moco_v3_schema
  - _self_

name: moco_v3             # registry name in r900ssl.objectives.OBJECTIVES; the views recipe is "moco_v3" (2 views)
temperature: null         # InfoNCE tau; null: 0.2 for ViT, 1.0 for ResNet (MoCo v3 CONFIG.md)
momentum: 0.99            # base momentum m0 of the key encoder, raised to 1 by a per-step cosine (--moco-m-cos)
hidden_dim: 4096          # hidden width of projector and predictor MLPs (--moco-mlp-dim; CPU smoke: 64)
out_dim: 256              # output dimension of projector and predictor (--moco-dim; CPU smoke: 32)
projector_layers: null    # projector depth; null: 3 for ViT, 2 for ResNet (MoCo v3 Sec. 4)
predictor_layers: 2       # predictor depth (MoCo v3 Sec. 4)
predictor_last_bn: null   # BN on the predictor output; null: on for ViT, off for ResNet (MoCo v3 builder)
freeze_patch_embed: true  # ViT: random, frozen patch projection (MoCo v3 Sec. 4.2 stability trick, --stop-grad-conv1)
fixed_pos_embed: true     # ViT: frozen 2-D sin-cos position embedding, as MoCo v3's ViTs
keep_weights: false       # true: freeze patch / position embeddings as loaded (continued pre-training) instead of re-drawing them
