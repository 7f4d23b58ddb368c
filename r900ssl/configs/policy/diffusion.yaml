# Diffusion Policy, CNN hybrid (Chi et al., RSS 2023): the "DP" row of R900's Tab. VII. Defaults are the
# original train_diffusion_unet_hybrid_workspace.yaml (docs/policies.md#diffusion-policy).
# Keys and types: r900ssl.policies.diffusion.DiffusionConfig (stored as policy/diffusion_schema; an unknown key fails here).
defaults:
  - diffusion_schema
  - _self_

name: diffusion  # registry key in r900ssl.policies.POLICIES
encoder:  # the vision net, trained end-to-end from scratch as in the original
  name: resnet18  # r900ssl.encoders name (resnet_tiny for CPU smoke runs; a ViT works too)
  checkpoint: null  # optional pre-trained weights (local file); null = random init as the original
  freeze: false  # true keeps a pre-trained encoder fixed (then set group_norm=false)
  kwargs: {}  # extra build_encoder arguments (image_size is set from the crop)
image_size: 128  # the policy's input side; other frame sizes are area-resized (data.image_size=128 does it once on loading)
crop_ratio: 0.9048  # random-crop side / frame side in training, centre crop at inference (76/84 originally)
group_norm: true  # replace every BatchNorm2d by GroupNorm(C // 16, C) (EMA and BatchNorm do not mix)
pool: spatial_softmax  # spatial_softmax (robomimic VisualCore, the hybrid's choice) | avg (global pool)
num_kp: 32  # spatial-softmax keypoints
feature_dim: 64  # image feature size after the keypoint projection (robomimic feature_dimension)
feature_activation: relu  # relu: robomimic ObservationEncoder's ReLU on the image feature (the reference) | none
pixel_norm: range  # range: pixels in [-1, 1] (the reference's image range normaliser) | encoder: the encoder's mean/std (for a frozen pre-trained encoder)
horizon: 16  # predicted action steps per chunk (R900: 16-step prediction horizon)
n_obs_steps: 2  # observation history (R900: 2-step observations)
n_action_steps: 8  # executed steps per chunk, from the current step on (R900: 8-step execution)
num_train_timesteps: 100  # DDPM diffusion steps in training
beta_schedule: squaredcos_cap_v2  # DDPM noise schedule (fixed_small variance, clip to [-1, 1], epsilon target)
sampler: ddpm  # ddpm (all num_train_timesteps steps, the original) | ddim (num_inference_steps steps)
num_inference_steps: 100  # reverse steps at inference (ddpm: must be 100; ddim: e.g. 10)
down_dims: [512, 1024, 2048]  # UNet channels per level (hybrid workspace; ConditionalUnet1D's own default is [256, 512, 1024])
kernel_size: 5  # temporal conv kernel
n_groups: 8  # GroupNorm groups inside the UNet
step_embed_dim: 128  # diffusion-step embedding size (hybrid workspace; the class default is 256)
use_ema: true  # evaluate with the EMA weights
ema_power: 0.75  # EMAModel power: decay = 1 - (1 + n / inv_gamma) ** -power
ema_inv_gamma: 1.0  # EMAModel inv_gamma
ema_max_value: 0.9999  # EMAModel max decay
ema_min_value: 0.0  # EMAModel min decay
ema_update_after_step: 0  # EMAModel update_after_step
sample_seed: null  # seed of the sampling noise at each reset(); null = the global torch RNG
train:  # optimisation (the original: AdamW lr 1e-4, betas (0.95, 0.999), wd 1e-6, cosine, 500 warm-up, batch 64)
  optimizer: adamw  # AdamW (decoupled weight decay)
  schedule: cosine  # cosine decay after the warm-up
  lr: 1.0e-4  # peak learning rate
  betas: [0.95, 0.999]  # AdamW betas
  weight_decay: 1.0e-6  # AdamW weight decay
  warmup_steps: 500  # linear warm-up steps, then cosine to 0
  batch_size: 64  # windows per step
  max_steps: 100000  # optimisation steps (the original trains ~3000 epochs; set per data set size)
