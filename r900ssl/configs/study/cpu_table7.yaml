# @package _global_
# Table VII at CPU scale (measured on 2 cores from an empty run folder: docs/study.md): frozen MoCo v3 +
# BC-GMM against the two end-to-end policies, BC-GMM with its CNN trained from scratch and Diffusion
# Policy (CNN hybrid, 2 observation steps, 16-step horizon, 8 executed), with each row's measured
# CPU-core-hours priced. Every row gets the same demonstrations and 50 rollouts from the full (varied)
# start distribution. Settings beyond the paper, each declared in the report: the two-layer task, the
# bottom camera, tiny nets at 64 px, the BC-GMM recipe of cpu_table4 (relative action frame, trained up
# to success), a second MoCo row read by a spatial softmax over its tokens, and DDIM with 10 steps
# for Diffusion Policy's rollouts (DDPM's 100 steps cost 5x the CPU time per chunk: docs/policies.md).
name: cpu_table7
target_task: stack_two_layer  # two-layer stacking: S_grasping and S_two (the report says so)
image_size: 64  # px, demonstrations, policies and rollouts
policy_camera: bottom  # the policies' camera (the paper: top; measured there: 0-1/50 grasps)
workers: 2  # simulation processes
frames:
  episodes: 30  # planar-pushing episodes
  max_steps: 100  # frames per episode (3,000 frames)
  image_size: 64  # px of the pushing video
  camera: bottom  # pre-train on the policies' own camera
encoders:
  moco_vit_tiny: {objective: moco_v3, arch: vit_tiny, stands_for: vit_small, data: random, experiment: moco_vits, steps: 300, overrides: []}  # MoCo v3 (Random)
demos:
  episodes: 400  # scripted-expert demonstrations (the paper: 200 human ones)
  heldout: 10  # held-out demonstrations for PE
  overrides:  # the demonstrator of cpu_table4: grasps at its current yaw, opened to 26 mm, one pace
    - expert.grasp_yaw=keep
    - expert.hold_gap=0.026
    - expert.pace=[1.0,1.0]
policy_train:
  overrides:  # every row, BC-GMM or Diffusion Policy
    - data.until_success=true  # train up to the step that completed the task (a rollout ends there)
    - trainer.progress=false  # no bar inside the study's output
policies:
  moco_vit_tiny_bc_gmm:  # Tab. VII's first row: frozen MoCo ViT + BC-GMM, the paper's pooled readout
    policy: bc_gmm
    config: bc_gmm_tiny
    encoder: moco_vit_tiny
    steps: 20000
    overrides: [policy.action_frame=relative, policy.mean_activation=none, policy.eval_sampling=mode, policy.feature_norm=true]
  moco_vit_tiny_spatial_bc_gmm:  # the same encoder read by a spatial softmax over its tokens (beyond the paper)
    policy: bc_gmm
    config: bc_gmm_tiny
    encoder: moco_vit_tiny
    steps: 15000
    overrides: [policy.action_frame=relative, policy.mean_activation=none, policy.eval_sampling=mode, policy.feature_norm=true, policy.readout=spatial_softmax]
  bc_end_to_end:  # Tab. VII's "BC": the same head with its encoder trained from scratch
    policy: bc_gmm
    encoder: end_to_end
    arch: resnet_tiny  # CPU stand-in for ResNet18
    stands_for: resnet18
    config: bc_gmm_e2e
    steps: 1500  # each step runs the CNN
    overrides: [policy.action_frame=relative, policy.mean_activation=none, policy.eval_sampling=mode, "policy.hidden_dims=[256,256]", policy.train.lr=1e-3, policy.train.batch_size=64, policy.feature_norm=false]
  diffusion_policy:  # Tab. VII's "DP": CNN hybrid, its ResNet trained end to end with the UNet
    policy: diffusion
    encoder: end_to_end
    arch: resnet_tiny  # r900ssl/configs/policy/diffusion_tiny.yaml's vision net, the CPU stand-in for ResNet18
    stands_for: resnet18
    config: diffusion_tiny  # the original algorithm (2 obs, horizon 16, 8 executed, EMA, AdamW, cosine) with tiny nets
    steps: 8000  # about 0.2 s a step at batch 32 on 2 cores
    overrides: [policy.train.batch_size=32, policy.train.warmup_steps=200, policy.sampler=ddim, policy.num_inference_steps=10]
eval:
  rollouts: 50  # rollouts per row from the environment's default start distribution
saliency:
  enabled: false  # not needed for the table
