# python -m r900ssl.train_policy policy=bc_gmm encoder=<name> encoder.checkpoint=<file> data.episodes=<dir>
# A policy head on a (frozen) encoder, trained on demonstrations with the one trainer (docs/policies.md).
# Smoke run on a CPU: policy=bc_gmm_tiny. Sweep encoders: -m encoder=resnet_tiny,vit_tiny.
defaults:
  - _self_
  - policy: bc_gmm  # r900ssl/configs/policy/<name>.yaml: bc_gmm | bc_gmm_tiny | bc_gmm_e2e | diffusion | diffusion_tiny
  - encoder: null  # r900ssl/configs/encoder/<name>.yaml; null = the policy's own encoder node (policy.encoder)
  - override hydra/job_logging: r900  # r900ssl/configs/hydra/job_logging/r900.yaml: the console, no library chatter

encoder:  # merged into policy.encoder; with `encoder=<name>` its name and build arguments replace the policy's
  checkpoint: null  # pre-trained encoder weights (local file, any format build_encoder reads); null = the policy's
  freeze: null  # true = frozen (R900), false = fine-tune end-to-end; null = the policy's default

data:
  episodes: ???  # demonstrations: an .hdf5 episode file, a directory of them, a LeRobot dataset folder, a robomimic .hdf5, or a list
  format: auto  # auto | r900 | lerobot | robomimic; auto: a folder with meta/info.json is LeRobot, other non-r900 HDF5 robomimic
  keys:  # LeRobot / robomimic key map (docs/data.md); null = the format's default
    top: null  # the policy's camera: LeRobot observation.images.<name> (default: the first camera), robomimic agentview_image
    proprio: null  # state keys concatenated into proprio: LeRobot [observation.state], robomimic [robot0_eef_pos, robot0_eef_quat, robot0_gripper_qpos]
    actions: null  # the action key: LeRobot action, robomimic actions (any width: the heads take it from the data)
  only_success: true  # train on successful episodes only
  max_episodes: null  # use the first N episodes (R900 Paradigm II: 200 demonstrations); null = all
  skip_idle_steps: null  # drop steps after which nothing moved (pauses); null = auto: on for one-step policies (BC-GMM)
  until_success: false  # true: train only on steps up to the one that completed the task (episodes' success_step, written by r900ssl.generate); the release and retreat after it are left out, as a rollout ends at success
  val_fraction: 0.1  # share of episodes held out for PE (split by episode); robomimic mask/train + mask/valid replace it
  split_seed: 0  # seed of the train/validation split
  camera: top  # the policy's camera (R900: top)
  image_size: null  # resize frames on loading (px); null = as stored (encoders resize to their input)
  num_workers: 0  # DataLoader workers for image windows (cached features need none)

features:
  cache: true  # frozen encoder: encode every frame once and train on cached features
  cache_dir: runs/feature_cache  # where cached features live (keyed by encoder weights + data + preprocessing)
  batch_size: 64  # frames per encoder forward while caching

trainer:  # r900ssl.engine.trainer.TrainerConfig; defaults come from the policy's `train` block
  max_steps: ${policy.train.max_steps}  # optimisation steps (BC-GMM: 50,000)
  batch_size: ${policy.train.batch_size}  # windows per step
  optimizer: ${oc.select:policy.train.optimizer,adamw}  # adam (BC-GMM) | adamw (Diffusion Policy)
  lr: ${policy.train.lr}  # learning rate
  betas: ${oc.select:policy.train.betas,[0.9,0.999]}  # Adam(W) betas
  weight_decay: ${policy.train.weight_decay}  # weight decay / L2
  warmup_steps: ${oc.select:policy.train.warmup_steps,0}  # linear warm-up steps
  schedule: ${oc.select:policy.train.schedule,cosine}  # constant (BC-GMM) | cosine (Diffusion Policy)
  grad_clip: null  # max gradient norm; null = none
  precision: fp32  # fp32 | bf16 autocast (GPU)
  ckpt_every: 5000  # steps between checkpoints (resume from run_dir/checkpoints/last.pt)
  log_every: 100  # steps averaged per log row (metrics.csv: loss = nll, pe in env units)
  seed: ${seed}  # global seed
  device: ${device}  # auto | cpu | cuda
  progress: true  # tqdm bar
  resume: true  # continue from run_dir/checkpoints/last.pt when it exists

eval:
  val_every: 0  # steps between validation-PE evaluations during training; 0 = only at the end
  val_batch_size: 256  # windows per PE batch

name: ${policy.name}_${oc.select:encoder.name,${policy.encoder.name}}  # run name
run_dir: ${hydra:runtime.output_dir}  # checkpoints, logs, policy.pt = Hydra's output dir (hydra.run.dir below); rerunning the same command resumes here
seed: 0  # global seed (weights, batches)
device: auto  # auto | cpu | cuda

plugins: []  # modules imported first: outside code that registers objectives, heads, encoders (docs/extending.md)

hydra:
  output_subdir: null  # Hydra writes no .hydra/ before the checks; the run writes it once it has started cleanly (r900ssl.cli.record_hydra_files)
  run:
    dir: ${r900.run_dir:runs/policy/${name}}  # the run folder; run_dir=X or hydra.run.dir=X moves it
  sweep:
    dir: runs/policy/multirun  # -m: every job's run folder is a sub-folder of this one
    subdir: ${hydra.job.num}_${name}  # e.g. 0_bc_gmm_resnet_tiny; same command, same folders
