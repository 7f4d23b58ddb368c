# @package _global_
# cpu_table4's spatial-softmax rows, MoCo v3 against the random-init encoder, each trained with four seeds
# and rolled out 50 times per seed from the full (varied) start distribution: does pre-training beat random
# init over training seeds, not only over the rollouts of one training? (docs/findings.md, "One
# training run per row"). The frames, encoder, demonstrations and recipe are cpu_table4's; only the rows
# and the seeds differ. 38 min on 2 cores (measured: docs/study.md).
name: cpu_seeds
target_task: stack_two_layer  # two-layer stacking: S_grasping and S_two (the report says so)
image_size: 64  # px, demonstrations, policies and rollouts (vit_tiny's input)
policy_camera: bottom  # the policies' camera (the paper: top; measured there: 0-1/50 grasps)
workers: 2  # simulation processes
frames:
  episodes: 30  # planar-pushing episodes
  max_steps: 100  # frames per episode (3,000 frames)
  image_size: 64  # px of the pushing video
  camera: bottom  # the camera the encoders are pre-trained on: the policies' own
encoders:
  moco_vit_tiny: {objective: moco_v3, arch: vit_tiny, stands_for: vit_small, data: random, experiment: moco_vits, steps: 300, overrides: []}  # MoCo v3
  untrained_vit_tiny: {arch: vit_tiny, stands_for: vit_small, data: untrained}  # the same ViT at random init, frozen
demos:
  episodes: 400  # scripted-expert demonstrations (the paper: 200 human ones)
  heldout: 10  # held-out demonstrations for PE
  overrides:  # the demonstrator (beyond the paper's): grasps at its current yaw, opened to 26 mm, one pace
    - expert.grasp_yaw=keep
    - expert.hold_gap=0.026
    - expert.pace=[1.0,1.0]  # every demonstration at the same speed (a one-step policy cannot see a demonstration's pace)
policy_train:
  overrides:  # the one BC-GMM recipe of every frozen row
    - policy.action_frame=relative  # the move from the current pose, not the absolute target
    - policy.mean_activation=none  # unbounded means (measured better than tanh here)
    - policy.eval_sampling=mode  # deterministic mixture mode
    - policy.feature_norm=true  # standardised frozen features
    - data.until_success=true  # train up to the step that completed the task (a rollout ends there)
    - trainer.progress=false  # no bar inside the study's output
policies:  # the spatial readout of cpu_table4 (its pooled rows grasp 0-2/50 for every encoder)
  moco_vit_tiny_spatial_bc_gmm: {policy: bc_gmm, config: bc_gmm_tiny, encoder: moco_vit_tiny, steps: 15000, overrides: [policy.readout=spatial_softmax]}
  untrained_vit_tiny_spatial_bc_gmm: {policy: bc_gmm, config: bc_gmm_tiny, encoder: untrained_vit_tiny, steps: 15000, overrides: [policy.readout=spatial_softmax]}
training_seeds: [0, 1, 2, 3]  # four trainings a row: the smallest number whose permutation test can reach p < 0.05 (2/70)
eval:
  rollouts: 50  # rollouts per row from the environment's default start distribution
saliency:
  enabled: false  # not needed for the ranking
