# Diffusion Policy sized for a CPU smoke run: same algorithm as diffusion.yaml, tiny nets, 64 px.
defaults:
  - diffusion  # every key of r900ssl/configs/policy/diffusion.yaml, then the changes below
  - _self_
encoder:
  name: resnet_tiny  # narrow one-block-a-stage ResNet (r900ssl.encoders)
image_size: 64  # 64 px frames (a 58 px crop gives a 2x2 map for the spatial softmax)
num_kp: 16  # fewer keypoints
feature_dim: 32  # smaller image feature
down_dims: [32, 64, 128]  # small UNet (still three levels: horizon 16 -> 8 -> 4)
step_embed_dim: 32  # small step embedding
train:
  lr: 1.0e-3  # a rate that moves a tiny net in a few hundred steps
  warmup_steps: 20  # short warm-up
  batch_size: 16  # windows per step
  max_steps: 200  # smoke-run length
