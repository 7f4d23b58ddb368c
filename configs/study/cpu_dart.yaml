# @package _global_
# cpu_seeds with DART-style demonstrations: the expert's executed (x, y) is disturbed by 2 mm (AR(1), step
# correlation 0.9) while each demonstration records the expert's own command, so the demonstrations show
# the way back from where a policy's errors put the arm (docs/resolving_power.md, "DART"). Everything else
# is cpu_seeds': frames, MoCo encoder, 400 demonstrations, recipe, four training seeds a row, 50 rollouts
# per seed from the full start distribution.
name: cpu_dart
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
  overrides:  # the demonstrator (beyond the paper's): grasps at its current yaw, opened to 26 mm, one pace (docs/resolving_power.md)
    - expert.grasp_yaw=keep
    - expert.hold_gap=0.026
    - expert.pace=[1.0,1.0]  # every demonstration at the same speed (a one-step policy cannot see a demonstration's pace)
    - expert.execution_noise=0.002  # DART: the executed (x, y) drifts off the plan by 2 mm (AR(1), corr 0.9); the demonstration records the expert's command
policy_train:
  overrides:  # the one BC-GMM recipe of every frozen row (docs/resolving_power.md)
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
