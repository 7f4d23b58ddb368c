# Diffusion Policy with ConditionalUnet1D's constructor defaults (down_dims [256, 512, 1024], step embedding
# 256; 67M UNet parameters) instead of the hybrid workspace's [512, 1024, 2048] / 128 (~252M).
defaults:
  - diffusion  # every key of r900ssl/configs/policy/diffusion.yaml, then the changes below
  - _self_
down_dims: [256, 512, 1024]  # UNet channels per level (the class default of the original code)
step_embed_dim: 256  # diffusion-step embedding size (the class default)
