# @package encoder
# timm's ViT-S (vit_small_patch16_224, = DeiT-S and DINO's ViT-S/16): 6 attention heads.
num_heads: 6  # attention heads of the ViT (timm's ViT-S)
