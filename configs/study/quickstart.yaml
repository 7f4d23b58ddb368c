# @package _global_
# The whole study in minutes on 2 CPU cores: tiny encoders, a few hundred steps, a few dozen demos.
# Tuned so that a trained policy still succeeds sometimes (docs/study.md lists what it measured).
name: quickstart
target_task: stack_two_layer  # the two-layer task (paper Paradigm I), short enough to learn from ~40 demos
image_size: 64  # px, both cameras: vit_tiny / resnet_tiny work at 64 px
frames:
  episodes: 16  # planar-pushing episodes (x max_steps frames)
  max_steps: 100  # frames per pushing episode
  image_size: 64  # px of the pushing video
encoders:
  moco_vit_tiny:
    objective: moco_v3  # MoCo v3, the paper's best objective on random frames
    arch: vit_tiny  # 4-block ViT, patch 8, 64 px
    stands_for: vit_small  # fills the paper's ViT-S cells (noted in the report)
    data: random  # pre-trained on the random-exploration frames above
    experiment: moco_vits  # r900ssl.pretrain experiment whose objective settings we start from
    steps: 300  # pre-training steps
    overrides: []  # extra r900ssl.pretrain overrides for this encoder
demos:
  episodes: 40  # scripted-expert demonstrations for BC
  heldout: 5  # held-out demonstrations for PE
policies:
  moco_vit_tiny_bc_gmm:
    policy: bc_gmm  # the paper's BC with a 5-mode Gaussian mixture
    config: bc_gmm_tiny  # configs/policy/bc_gmm_tiny.yaml: 256-256 MLP, lr 1e-3 (a CPU-sized BC-GMM)
    encoder: moco_vit_tiny  # frozen, features cached once
    steps: 3000  # BC iterations (paper: 50,000)
    overrides: []  # extra r900ssl.train_policy overrides
  bc_end_to_end:
    policy: bc_gmm  # Tab. VII's "BC": the same head ...
    encoder: end_to_end  # ... with its image encoder trained from scratch together with it
    arch: resnet_tiny  # CPU stand-in for the paper's ResNet18
    stands_for: resnet18  # fills the BC row of Tab. VII (noted in the report)
    config: bc_gmm_e2e  # configs/policy/bc_gmm_e2e.yaml
    steps: 1500  # iterations (each one runs the CNN, so fewer than on cached features)
    overrides:  # a CPU-sized head and recipe
      - "policy.hidden_dims=[256,256]"  # small MLP
      - policy.train.lr=1e-3  # learning rate
      - policy.train.batch_size=64  # windows per step
eval:
  rollouts: 20  # the paper's number of trials
saliency:
  frames: 4  # frames in the saliency grid
collect:  # Paradigm I at test scale (tests/collect/test_bootstrap.py): S1 random grasps, then pi_2 collects
  enabled: true  # run the collection step (Tab. II rows S1 and S2)
  overrides:  # the collector's smallest honest setting (docs/collect.md, "Measured")
    - sim.image_size=48  # px
    - sim.green_region=[0,0,0.003]  # green starts within 3 mm of the plate centre
    - sim.red_start=[-0.04,-0.04]  # red fixed
    - sim.random_sample_half=0.02  # random pick-ups over the central 4 cm x 4 cm
    - budget.random_successes=12  # S1 stops after 12 successes
    - budget.take=12  # pi_2 trains on those 12
    - budget.successes=1000  # S2 stops on its episode cap instead
    - policy.kwargs.encoder.freeze=true  # frozen random ResNet-tiny, cached features
    - policy.kwargs.hidden_dims=[128,128]  # small GMM head
    - policy.trainer.max_steps=3000  # BC iterations
    - +policy.kwargs.eval_sampling=mode  # deterministic mixture mode
    - +policy.kwargs.mean_activation=none  # unbounded GMM means: this setting was tuned with them (tanh: 0/20 in the test)
    - policy.trainer.lr=1e-3  # learning rate
    - policy.trainer.progress=false  # no bar inside the study's output
  stages:
    - {stage: s1, overrides: []}  # S1: random grasps until 12 successes
    - {stage: s2, overrides: [stage.max_episodes=20]}  # S2: 20 episodes of pi_2
