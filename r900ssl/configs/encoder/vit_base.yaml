# ViT-B/16: 768-d, 12 blocks, 12 heads (the same in timm, MAE, MoCo v3 and DINO), 86M parameters.
name: vit_base  # registry name in r900ssl.encoders.ENCODERS
num_heads: 12  # attention heads
image_size: 224  # input side (px)
drop_path_rate: 0.0  # stochastic depth (DINO ViT-B: 0.1)
pretrained: null  # local checkpoint to start from; never downloaded
