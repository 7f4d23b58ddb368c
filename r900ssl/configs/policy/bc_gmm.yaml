# BC-GMM (robomimic BC with a Gaussian-mixture head) on a frozen encoder: R900 Sec. IV-B/IV-C, "five kernels,
# a learning rate of 1e-4, L2 weight decay of 1e-4 and 50,000 iterations" (docs/policies.md#bc-gmm).
# Keys and types: r900ssl.policies.bc_gmm.BCGMMConfig (stored as policy/bc_gmm_schema; an unknown key fails here).
defaults:
  - bc_gmm_schema
  - _self_

name: bc_gmm  # registry key in r900ssl.policies.POLICIES
encoder:  # the image encoder under the head; `encoder=<name>` and encoder.* on the command line replace it
  name: resnet18  # r900ssl.encoders name (resnet_tiny / vit_tiny for CPU runs)
  checkpoint: null  # pre-trained weights (local file); null = random init
  freeze: true  # frozen = requires_grad False + eval mode (the paper's protocol); false = end-to-end "BC"
  kwargs: {}  # extra build_encoder arguments (image_size, norm, num_heads, ...)
num_modes: 5  # mixture components ("five kernels")
hidden_dims: [1024, 1024]  # MLP widths (robomimic actor_layer_dims default)
min_std: 1.0e-4  # added to the softplus scales (robomimic min_std)
mean_activation: tanh  # tanh: component means squashed into (-1, 1), the normalised action range (robomimic GMMActorNetwork, use_tanh=false) | none: unbounded
low_noise_eval: true  # at evaluation every std becomes min_std (robomimic low_noise_eval)
eval_sampling: sample  # sample: draw a component by its weight, take its mean (+1e-4 noise), as robomimic | mode: mean of the most probable component
feature_dim: null  # expected encoder feature size; null = take the encoder's (set it to catch a wrong encoder)
normalizer_mode: minmax  # action/proprio normalisation fitted on the training set: minmax ([-1, 1]) | gaussian | identity
feature_norm: false  # true: standardise frozen features per dimension (statistics fitted on the training set's cached features)
readout: pooled  # how the head reads the frozen encoder: pooled (R900: the encoder's vector) | keypoints (fixed spatial softmax of every token channel, 2C) | spatial_softmax (robomimic SpatialSoftmax trained with the head on the cached token grid) | attention (one learned query pools the cached token grid, trained with the head); beyond the paper except pooled
num_kp: 32  # keypoints of readout=spatial_softmax
attn_dim: 64  # readout=attention: channels the tokens are projected to, and the pooled vector's size
attn_heads: 4  # readout=attention: attention heads (attn_dim must be a multiple)
action_frame: absolute  # absolute: the commanded target (R900, robomimic) | relative: on relative_dims, the move from the current proprio to the target (beyond the paper)
relative_dims: [0, 1, 2, 3]  # action dimensions read relative to the proprio with action_frame=relative (x, y, z, yaw; the gripper stays absolute)
use_ema: false  # true: act with a power-law EMA of the trained readout and head (Diffusion Policy's EMAModel; beyond the paper and robomimic's BC)
ema_power: 0.75  # EMA power: decay = 1 - (1 + n) ** -power, capped at 0.9999
proprio_noise: [0.0, 0.0, 0.0, 0.0, 0.0]  # std of Gaussian noise added to the proprio while training, env units, per dimension (x, y, z m, yaw rad, gripper; one number sets all); robomimic's GaussianNoiseRandomizer (beyond the paper)
use_proprio: true  # concatenate the normalised 5-D proprio to the image feature (R900: "visual and proprioceptive")
n_obs_steps: 1  # observation steps (BC-GMM: the current step only)
n_action_steps: 1  # actions executed per prediction (BC-GMM: one)
train:  # optimisation (R900 / robomimic BC)
  optimizer: adam  # Adam with coupled L2 weight decay (robomimic: optim.Adam(weight_decay=l2))
  lr: 1.0e-4  # learning rate
  betas: [0.9, 0.999]  # Adam betas
  weight_decay: 1.0e-4  # L2 weight decay (on every trainable parameter, as robomimic)
  warmup_steps: 0  # no warm-up
  schedule: constant  # constant learning rate (robomimic BC default)
  batch_size: 100  # windows per step (robomimic default)
  max_steps: 50000  # iterations (R900)
