# CPU smoke ResNet: timm resnet18 with one block a stage and channels 16-32-64-128, 64 px, 0.3M params.
name: resnet_tiny  # registry name in r900ssl.encoders.ENCODERS
image_size: 64  # input side (px)
norm: batch  # batch | group
drop_path_rate: 0.0  # stochastic depth
pretrained: null  # local checkpoint to start from; never downloaded
