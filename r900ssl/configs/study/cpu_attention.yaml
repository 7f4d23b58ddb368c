# @package _global_
# cpu_seeds with a third readout: attention pooling (one learned query over the frozen token grid, trained
# with the head), which, unlike a spatial softmax, is not told where each token sits. A random-init timm ViT
# carries position only in a learned embedding drawn with std 0.02; MoCo v3 fixes it to the 2-D sin-cos
# one. So the attention rows add a control: the same random-init ViT with MoCo v3's fixed sin-cos position
# embedding (`pos_embed: sincos`), which separates the recipe's embedding from what pre-training learned.
# cpu_seeds' frames, MoCo encoder, 400 demonstrations, recipe, spatial rows and four training seeds a row
# are kept (their steps are reused); 50 rollouts per seed from the full start distribution
# (docs/findings.md, "Attention pooling").
defaults:
  - cpu_seeds
  - _self_

name: cpu_attention
encoders:
  untrained_sincos_vit_tiny: {arch: vit_tiny, stands_for: vit_small, data: untrained, kwargs: {pos_embed: sincos}}  # random init, MoCo v3's fixed sin-cos position embedding
policies:  # added to cpu_seeds' two spatial-softmax rows
  moco_vit_tiny_attention_bc_gmm: {policy: bc_gmm, config: bc_gmm_tiny, encoder: moco_vit_tiny, steps: 15000, overrides: [policy.readout=attention]}
  untrained_vit_tiny_attention_bc_gmm: {policy: bc_gmm, config: bc_gmm_tiny, encoder: untrained_vit_tiny, steps: 15000, overrides: [policy.readout=attention]}
  untrained_sincos_vit_tiny_attention_bc_gmm: {policy: bc_gmm, config: bc_gmm_tiny, encoder: untrained_sincos_vit_tiny, steps: 15000, overrides: [policy.readout=attention]}
