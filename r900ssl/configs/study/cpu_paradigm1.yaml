# @package _global_
# Paradigm I (paper Sec. IV-A, Tab. II) at CPU scale in the full workspace: S1's random grasps until 100
# successes, then pi_2 trained on all of them collects 200 episodes (measured on 2 cores from an empty run
# folder: docs/findings.md, "cpu_paradigm1"). Nothing about the starts is narrowed:
# the cubes start anywhere the environment puts them and S1 picks anywhere in the cube start square.
# The report says where episodes started, and whether S2's interval lies above S1's random-grasp rate.
# Settings beyond the paper, each declared in the report (docs/findings.md, "Paradigm I collection, measured"): pi_2 trains on
# 100 random successes (the paper's D_1 holds 50; with 50 here S2 measured 13/200 and 19/200), sees the
# bottom camera (the cube stays in view between the fingers) through a frozen random-init ViT-tiny read
# by a spatial softmax, and predicts the move from the current pose; 64 px cameras.
name: cpu_paradigm1
target_task: stack_two_layer  # no Paradigm-II policies here; the collector runs its own subtask
image_size: 64  # px
encoders: {}  # no pre-training: Paradigm I
policies: {}
collect:
  enabled: true
  overrides:
    - sim.image_size=64  # px, both cameras (policy input and colour detectors)
    - budget.random_successes=100  # S1 stops after 100 successes (the paper: 118 of 2365)
    - budget.take=100  # pi_2 trains on all 100 (the paper's D_1: 50)
    - budget.successes=1000  # S2 stops on its episode count instead
    - policy.camera=bottom  # the paper's policies see the top camera
    - policy.kwargs.encoder.name=vit_tiny  # frozen random-init ViT-tiny (patch 8, 64 px); Paradigm I has no pre-trained encoder
    - policy.kwargs.encoder.freeze=true  # cached token grids
    - +policy.kwargs.readout=spatial_softmax  # 32 learned keypoints over the token grid, trained with the head
    - +policy.kwargs.action_frame=relative  # the move from the current pose
    - +policy.kwargs.mean_activation=none  # unbounded mixture means, as the Paradigm-II studies
    - +policy.kwargs.eval_sampling=mode  # deterministic mixture mode
    - +policy.kwargs.feature_norm=true  # standardised frozen features
    - policy.kwargs.hidden_dims=[256,256]  # the Paradigm-II studies' head
    - policy.trainer.max_steps=15000  # BC iterations (the paper: 50,000)
    - policy.trainer.lr=1e-3  # learning rate
    - policy.trainer.weight_decay=0  # no L2
    - policy.trainer.progress=false  # no bar inside the study's output
  stages:
    - {stage: s1, overrides: []}  # S1: random grasps until 100 successes
    - {stage: s2, overrides: [stage.max_episodes=200]}  # S2: 200 episodes of pi_2
saliency:
  enabled: false
