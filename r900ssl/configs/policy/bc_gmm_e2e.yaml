# The end-to-end baseline "BC" of R900 Tab. VII: the BC-GMM head with a ResNet18 trained from scratch.
defaults:
  - bc_gmm  # every key of r900ssl/configs/policy/bc_gmm.yaml, then the changes below
  - _self_
encoder:
  name: resnet18  # ResNet18 (timm), random init
  checkpoint: null  # from scratch
  freeze: false  # trained together with the head (BatchNorm in train mode, gradients into the encoder)
