# ResNet-50 (timm resnet50, torchvision layout), 2048-d pooled features, 23.5M parameters.
name: resnet50  # registry name in r900ssl.encoders.ENCODERS
image_size: 224  # input side (px)
norm: batch  # batch | group (GroupNorm, 16 channels a group, as Diffusion Policy's encoder)
drop_path_rate: 0.0  # stochastic depth
pretrained: null  # local checkpoint to start from; never downloaded
