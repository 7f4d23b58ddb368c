# @package _global_
# Table IV at CPU scale (56 min on 2 cores from an empty run folder, measured: docs/study.md): which pre-training makes a
# frozen encoder useful? MoCo v3, DINO and MAE on one tiny ViT and the same simulated random-exploration
# frames, a random-init frozen encoder of the same architecture, and the end-to-end BC row; every row
# gets the same BC-GMM recipe, the same demonstrations and 50 rollouts from the full (varied) start
# distribution. The report ranks the rows and says which differences are significant.
# Settings beyond the paper, each declared in the report and measured in docs/findings.md:
# the two-layer task (the extended one does not fit the hour), the bottom camera (the cube stays in view
# between the fingers), the relative action frame, 400 demonstrations, and a second readout of every
# frozen encoder (a spatial softmax over its tokens), ranked apart from the paper's pooled rows.
name: cpu_table4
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
  dino_vit_tiny: {objective: dino, arch: vit_tiny, stands_for: vit_small, data: random, experiment: dino_vits, steps: 300, overrides: []}  # DINO
  mae_vit_tiny: {objective: mae, arch: vit_tiny, stands_for: vit_small, data: random, experiment: mae_vits, steps: 300, overrides: []}  # MAE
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
policies:  # every frozen encoder read two ways: the paper's pooled vector, and a spatial softmax over its tokens
  moco_vit_tiny_bc_gmm: {policy: bc_gmm, config: bc_gmm_tiny, encoder: moco_vit_tiny, steps: 20000, overrides: []}
  dino_vit_tiny_bc_gmm: {policy: bc_gmm, config: bc_gmm_tiny, encoder: dino_vit_tiny, steps: 20000, overrides: []}
  mae_vit_tiny_bc_gmm: {policy: bc_gmm, config: bc_gmm_tiny, encoder: mae_vit_tiny, steps: 20000, overrides: []}
  untrained_vit_tiny_bc_gmm: {policy: bc_gmm, config: bc_gmm_tiny, encoder: untrained_vit_tiny, steps: 20000, overrides: []}
  # The same heads reading the token grid with robomimic's spatial softmax (32 keypoints), trained with the
  # head while the encoder stays frozen (beyond the paper; ranked apart from the pooled rows).
  moco_vit_tiny_spatial_bc_gmm: {policy: bc_gmm, config: bc_gmm_tiny, encoder: moco_vit_tiny, steps: 15000, overrides: [policy.readout=spatial_softmax]}
  dino_vit_tiny_spatial_bc_gmm: {policy: bc_gmm, config: bc_gmm_tiny, encoder: dino_vit_tiny, steps: 15000, overrides: [policy.readout=spatial_softmax]}
  mae_vit_tiny_spatial_bc_gmm: {policy: bc_gmm, config: bc_gmm_tiny, encoder: mae_vit_tiny, steps: 15000, overrides: [policy.readout=spatial_softmax]}
  untrained_vit_tiny_spatial_bc_gmm: {policy: bc_gmm, config: bc_gmm_tiny, encoder: untrained_vit_tiny, steps: 15000, overrides: [policy.readout=spatial_softmax]}
  bc_end_to_end:  # Tab. VII's "BC": the same head with its encoder trained from scratch
    policy: bc_gmm
    encoder: end_to_end
    arch: resnet_tiny  # CPU stand-in for ResNet18
    stands_for: resnet18
    config: bc_gmm_e2e
    steps: 1500  # each step runs the CNN
    overrides: ["policy.hidden_dims=[256,256]", policy.train.lr=1e-3, policy.train.batch_size=64, policy.feature_norm=false]
eval:
  rollouts: 50  # rollouts per row from the environment's default start distribution
saliency:
  enabled: false  # not needed for the ranking
