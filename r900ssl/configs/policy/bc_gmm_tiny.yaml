# BC-GMM sized for a CPU smoke run: same algorithm as bc_gmm.yaml, tiny encoder and MLP, a few hundred steps.
defaults:
  - bc_gmm  # every key of r900ssl/configs/policy/bc_gmm.yaml, then the changes below
  - _self_
encoder:
  name: resnet_tiny  # narrow one-block-a-stage ResNet, 64 px (r900ssl.encoders)
hidden_dims: [256, 256]  # small MLP
train:
  lr: 1.0e-3  # a rate that fits a few demonstrations in a few hundred steps
  weight_decay: 0.0  # no L2: the smoke run should overfit
  batch_size: 64  # windows per step
  max_steps: 500  # smoke-run length
