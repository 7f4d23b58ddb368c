# ViT-S/16: 384-d, 12 blocks, 22M parameters. num_heads 12 = MoCo v3's ViT-S (the default here);
# timm's vit_small_patch16_224, DeiT-S and DINO's ViT-S have 6 heads. The weights have the same shapes.
name: vit_small  # registry name in r900ssl.encoders.ENCODERS
num_heads: 12  # attention heads: 12 (MoCo v3) or 6 (timm / DeiT / DINO)
image_size: 224  # input side (px)
drop_path_rate: 0.0  # stochastic depth (DINO ViT-S: 0.1)
pretrained: null  # local checkpoint to start from (timm / MAE / MoCo v3 / DINO / r900ssl format); never downloaded
