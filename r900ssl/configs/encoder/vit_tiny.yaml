# CPU smoke ViT: timm vit_tiny_patch16_224 cut to 4 blocks, 192-d, 3 heads, 8-px patches, 64 px, 1.8M params.
name: vit_tiny  # registry name in r900ssl.encoders.ENCODERS
image_size: 64  # input side (px), a multiple of the 8-px patch
drop_path_rate: 0.0  # stochastic depth
pretrained: null  # local checkpoint to start from; never downloaded
