# @package _global_
# The whole study in minutes on 2 CPU cores: tiny encoders, a few hundred pre-training steps, scripted demos.
# Set up to show a Paradigm-II policy learning from the full (varied) start distribution; one training seed per
# row, so a row's rate spreads from run to run (docs/findings.md). Beyond the paper, and said so in the report:
# the policies see the bottom camera (the cube stays in view between the fingers; from the top camera nothing
# grasped at this size) and predict the move from the current pose (policy.action_frame=relative).
name: quickstart
target_task: stack_two_layer  # the two-layer task (paper Paradigm I), short enough for a CPU
image_size: 64  # px, both cameras: vit_tiny / resnet_tiny work at 64 px
policy_camera: bottom  # the policies' camera (the paper: top)
frames:
  episodes: 16  # planar-pushing episodes (x max_steps frames)
  max_steps: 100  # frames per pushing episode
  image_size: 64  # px of the pushing video
  camera: bottom  # pre-train on the policies' own camera
encoders:
  moco_vit_tiny:
    objective: moco_v3  # MoCo v3, the paper's best objective on random frames
    arch: vit_tiny  # 4-block ViT, patch 8, 64 px
    stands_for: vit_small  # fills the paper's ViT-S cells (noted in the report)
    data: random  # pre-trained on the random-exploration frames above
    experiment: moco_vits  # r900ssl.pretrain experiment whose objective settings we start from
    steps: 300  # pre-training steps
    overrides: []  # extra r900ssl.pretrain overrides for this encoder
  untrained_vit_tiny:
    arch: vit_tiny  # the same ViT ...
    stands_for: vit_small
    data: untrained  # ... at random init, frozen: the row pre-training has to beat
demos:
  episodes: 400  # scripted-expert demonstrations for BC (BC from varied starts needs them)
  heldout: 5  # held-out demonstrations for PE
  overrides:  # the demonstrator (beyond the paper's): grasps at its current yaw, opened to 26 mm (fits the cube at any yaw), one pace, disturbed execution
    - expert.grasp_yaw=keep
    - expert.hold_gap=0.026
    - expert.pace=[1.0,1.0]  # every demonstration at the same speed (a one-step policy cannot see a demonstration's pace)
    - expert.execution_noise=0.002  # DART: the executed (x, y) drifts 2 mm off the plan (AR(1), corr 0.9); the demonstration records the expert's command
policy_train:
  overrides:  # every BC-GMM row below
    - policy.action_frame=relative  # the move from the current pose (beyond the paper)
    - policy.mean_activation=none  # unbounded mixture means (measured better than tanh here)
    - policy.eval_sampling=mode  # deterministic mixture mode
    - policy.feature_norm=true  # standardised frozen features (the token grid per channel under spatial_softmax)
    - data.until_success=true  # train up to the step that completed the task (a rollout ends there)
    - policy.proprio_noise=[0.002,0.002,0.002,0.0,0.02]  # proprio noise in training (2 mm, none on yaw, 0.02 opening), as the varied-starts test
    - trainer.progress=false  # no bar inside the study's output
policies:
  moco_vit_tiny_bc_gmm:
    policy: bc_gmm  # the paper's BC with a 5-mode Gaussian mixture
    config: bc_gmm_tiny  # r900ssl/configs/policy/bc_gmm_tiny.yaml: 256-256 MLP, lr 1e-3 (a CPU-sized BC-GMM)
    encoder: moco_vit_tiny  # frozen, features cached once; the paper's pooled readout
    steps: 15000  # BC iterations (paper: 50,000; 20,000 here ran past the 15-minute budget)
    overrides: []  # extra r900ssl.train_policy overrides
  untrained_vit_tiny_spatial_bc_gmm:
    policy: bc_gmm  # the same head ...
    config: bc_gmm_tiny
    encoder: untrained_vit_tiny  # ... on the random-init ViT
    steps: 15000
    overrides: [policy.readout=spatial_softmax]  # read spatially: robomimic's spatial softmax (32 keypoints) trained with the head on the frozen tokens (beyond the paper)
eval:
  rollouts: 20  # the paper's number of trials
saliency:
  frames: 4  # frames in the saliency grid
collect:  # Paradigm I at test scale (r900ssl/configs/scale/test.yaml, as tests/collect/test_bootstrap.py): S1 random grasps, then pi_2 collects
  enabled: true  # run the collection step (Tab. II rows S1 and S2)
  overrides:
    - +scale=test  # narrowed start region, 30 random successes, a frozen random-init ResNet-tiny under BC-GMM
    - policy.trainer.progress=false  # no bar inside the study's output
  stages:
    - {stage: s1, overrides: []}  # S1: random grasps until 30 successes
    - {stage: s2, overrides: [stage.max_episodes=20]}  # S2: 20 episodes of pi_2
