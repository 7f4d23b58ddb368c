# @package encoder
# MoCo v3's ViT: 12 attention heads (for ViT-S; timm's has 6). Applied to whichever ViT the run builds.
num_heads: 12  # attention heads of the ViT (MoCo v3's ViT-S)
