# ResNet-18 (timm resnet18, torchvision layout), 512-d pooled features, 11.2M parameters.
name: resnet18  # registry name in r900ssl.encoders.ENCODERS
image_size: 224  # input side (px)
norm: batch  # batch | group (GroupNorm, 16 channels a group, as Diffusion Policy's encoder)
drop_path_rate: 0.0  # stochastic depth
pretrained: null  # local checkpoint to start from; never downloaded
