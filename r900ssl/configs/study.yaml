# python -m r900ssl.study +study=<name>: the whole R900 study as resumable steps, then report.md/html.
# Pick a study with +study=quickstart | micro | cpu_table4 | cpu_seeds | cpu_table7 | cpu_paradigm1 | paper_table4 | paper_table5 | paper_table7 (r900ssl/configs/study/).
# Every key below is a default that a study file or a command-line override may change.
defaults:
  - cost: default  # $/h rates of paper Tab. I and Tab. VII (r900ssl/configs/cost/default.yaml)
  - override hydra/job_logging: r900  # r900ssl/configs/hydra/job_logging/r900.yaml: the console, no library chatter
  - _self_

name: null  # the study's name; set by the study file (r900ssl/configs/study/<name>.yaml)
run_dir: ${hydra:runtime.output_dir}  # run folder = Hydra's output dir (below); rerunning the same command resumes here, skipping finished steps
redo: []  # step names to rerun even when finished (their dependants rerun too), e.g. [report]
only: []  # run only these steps and what they need (empty: the whole study)
dry_run: false  # print the steps and their state (done / todo / stale / partial), run nothing
device: auto  # cpu | cuda | auto: where pre-training and policy training run
devices: 1  # GPUs (or CPU processes) a training step uses; multiplies its measured hours for cost
workers: 2  # parallel worker processes for simulation (frames, demonstrations, rollouts)
seed: 0  # base seed; every step derives its own seeds from it
target_task: stack_extended  # task the policies learn: stack_extended (paper Tab. IV/V/VII) or stack_two_layer (not `task`: that name is the simulator's config group)
image_size: 128  # px, both cameras, for demonstrations, policies and rollouts
policy_camera: top  # the camera the policies see: top (R900) | bottom (looks up through the plate: the cube stays in view between the fingers; beyond the paper)
python: null  # interpreter for the entry points the steps call; null = the one running the study
cpu_core_usd_per_h: 0.05  # price of one CPU core-hour, for steps that ran on CPU (≈ a cloud vCPU)

frames:  # Paradigm II random-exploration frames (paper Sec. III-B)
  source: null  # null: simulate planar-pushing video; else a folder of videos/images/episode files, or frame shards
  episodes: 20  # planar-pushing episodes to simulate (source=null)
  max_steps: 100  # control steps (frames) per simulated pushing episode
  image_size: 128  # px of the simulated pushing video
  stride: 1  # keep every stride-th frame when sharding user videos
  resize: 256  # short side (px) of frames in the shards, when sharding user data
  camera: top  # camera taken from episode files
  frames_per_shard: 10000  # frames per shard

encoders: {}  # name -> {arch, data: random | imagenet | untrained (random init, frozen), objective, stands_for, experiment, recipe, steps, overrides}; docs/study.md
imagenet_weights:  # local ImageNet checkpoints for Tab. IV's ImageNet columns (nothing is downloaded)
  mae: null  # path to an MAE ViT-S/16 checkpoint (MAE release or timm format)
  moco_v3: null  # path to a MoCo v3 ViT-S checkpoint (MoCo v3 release or timm format)
  dino: null  # path to a DINO ViT-S/16 checkpoint (DINO release or timm format)
pretrain:
  trainer: cpu_smoke  # trainer config of r900ssl.pretrain (cpu_smoke | default | ...)
  overrides: []  # Hydra overrides added to every pre-training run

demos:  # scripted-expert demonstrations standing in for the paper's 200 human ones
  episodes: 200  # training demonstrations
  heldout: 10  # held-out demonstrations for PE
  max_steps: null  # episode length cap; null = the environment's default
  overrides: []  # extra r900ssl.generate overrides for both demonstration sets (e.g. expert.grasp_yaw=keep)

policies: {}  # name -> {policy: bc_gmm | diffusion, encoder: <encoders key> | end_to_end, steps, overrides}
training_seeds: null  # e.g. [0,1,2]: train (and evaluate) every policy once per seed; the report then tests rows over seeds. null: one run with `seed`
policy_train:
  overrides: []  # Hydra overrides added to every r900ssl.train_policy run

eval:
  rollouts: 20  # simulator rollouts per policy (the paper: 20 trials)
  overrides: []  # Hydra overrides added to every r900ssl.evaluate run

saliency:
  enabled: true  # draw FullGrad saliency grids for each pre-trained encoder's policy
  frames: 4  # frames per grid
  overrides: []  # Hydra overrides added to every r900ssl.saliency run

collect:  # Paradigm I random-action bootstrapping (Tab. I, II, VI); optional
  enabled: false  # run python -m r900ssl.collect as a step
  overrides: []  # Hydra overrides for every r900ssl.collect invocation (r900ssl/configs/collect.yaml)
  stages: []  # invocations in order, each {stage: s1, overrides: [...]}; empty = the collector's whole sequence

report:
  title: null  # report title; null = "R900 study: <name>"

plugins: []  # modules imported first: outside code that registers objectives, heads, encoders (docs/extending.md)

hydra:
  run:
    dir: ${r900.run_dir:runs/${name}}  # the run folder, runs/<name>; run_dir=X or hydra.run.dir=X moves it
  sweep:
    dir: runs/study/multirun  # -m: every study's run folder is a sub-folder of this one
    subdir: ${hydra.job.num}_${name}
  output_subdir: null  # the resolved config is saved as <run_dir>/config.yaml instead
  job:
    chdir: false  # steps resolve relative paths against the directory the command was run from
