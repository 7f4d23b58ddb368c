# python -m r900ssl.collect: Paradigm I staged bootstrapping (paper Sec. IV-A, Tab. I, II, VI).
# One stage:  python -m r900ssl.collect +stage=s1 output=runs/boot
# Sequence:   python -m r900ssl.collect output=runs/boot            (runs `sequence` in order)
# Re-running the same command resumes an interrupted run; finished stages are skipped.
defaults:
  - cost: default  # Tab. I / Tab. VII hourly rates
  - _self_
  - override hydra/job_logging: r900  # r900ssl/configs/hydra/job_logging/r900.yaml: the console, no library chatter

output: outputs/collect  # the run folder (episodes, policies, state.json, report/)
run_dir: ${output}  # alias of output (the report entry point takes run_dir=)
seed: 0  # run seed: episode k of a stage uses seed * 10_000_000 + stage.seed_base + k
sequence: [s1, s2, s3_12, s3_12E, s3_1, s4, s5, s6_45, s6_45E, s6_4]  # stages run when no +stage= is given
report: true  # write report/ (Markdown + PNG) and collection.json after the stage(s)

budget:  # sizes the stage configs refer to; the paper's values by default
  successes: 50  # successes a policy stage collects before it stops (S2, S5)
  random_successes: 100  # successes of the random stages S1, S4 (the {1}/{4} variants train on 100)
  take: 50  # episodes per source stage in a composition (Eq. 1 selects this many)
  trials: 100  # episodes of each S3 variant (Tab. II: 100)
  trials_full: 200  # episodes of each S6 variant (Tab. II: ~204)
  max_episodes: 20000  # safety cap on any stage's episode count

sim:
  image_size: 64  # px, both cameras (policy input and colour detectors)
  offsamples: 0  # MSAA samples of the off-screen renderer (0 renders ~1.7x faster)
  green_region: null  # [cx, cy, half] (m): green starts uniformly in this square; null: anywhere (paper)
  red_start: null  # [x, y] (m): fixed red start; null: random (paper)
  random_sample_half: null  # m: S1's random pick-ups are uniform in |x|, |y| <= this; null: the cube start square
  drop_region: near_red  # S4 random drop-off region: near_red | workspace
  drop_radius: 0.042  # m, radius of the near_red drop-off disc (calibrated in docs/sim.md: ~1.8 % random stacks, the paper says 2 %)

clock:  # the collection's own clock: robot time at the real arm's speed (r900ssl/collect/clock.py)
  step_s: 0.1  # s per control step (10 Hz position control)
  reset_s: 50.0  # s per episode for the automated reset (Tab. I implies ~55 s per episode)

balance:
  positions: estimated  # green start positions for Eq. 1 / L1_avg: estimated (tracker) | true (simulator)

services:  # the monitoring services (r900ssl/collect/services)
  transport: inproc  # inproc (threads, one machine) | zmq (processes over ZeroMQ)
  address: tcp://127.0.0.1  # zmq broker address: tcp://127.0.0.1 (random ports) or ipc:///path/prefix
  heartbeat_s: 0.1  # s between a service's heartbeats
  stall_timeout_s: 2.0  # s without a heartbeat before a service counts as stalled and is restarted
  ack_timeout_s: 0.5  # s the robot waits for a frame's decision before replaying the episode's frames
  tracker:
    detector: colour  # colour (the simulator cell's colour detectors) or package.module:Class
    detector_kwargs: {}  # keyword arguments of the detector
  verifier:
    settle_frames: 2  # frames a success pattern must hold before its flag latches
    empty_opening: 0.05  # gripper opening below which a closed gripper holds nothing
    lift_z: 0.0105  # m, fingertip height above which the gripper counts as lifted
  manager:
    confirm_frames: 2  # frames a latched success must be seen before the episode ends as a success
    fail_frames: 3  # frames of "closed on nothing and lifted" before a missed grasp ends the episode
    fail_fast: true  # end missed grasps early (saves robot time)

policy:  # the data-collection policy pi_i (BC-GMM, paper Sec. V-A)
  name: bc_gmm  # policy head (registry name)
  camera: top  # the camera the policy sees: top (R900) | bottom (looks up through the plate: the cube stays in view between the fingers)
  kwargs:  # constructor arguments of the head
    encoder: {name: resnet_tiny, checkpoint: null, freeze: false, kwargs: {}}  # trained end to end: Paradigm I has no pre-trained encoder
    num_modes: 5  # GMM kernels (paper: 5)
    hidden_dims: [1024, 1024]  # MLP widths of the GMM head (robomimic BC-GMM)
  trainer:  # r900ssl.engine.TrainerConfig keys
    max_steps: 50000  # iterations (paper: 50,000)
    batch_size: 64  # samples per step
    lr: 1.0e-4  # paper: 1e-4
    weight_decay: 1.0e-4  # L2 weight decay (paper: 1e-4)
    optimizer: adam  # Adam with L2 decay, as robomimic
    schedule: constant  # robomimic BC-GMM keeps the learning rate constant
    ckpt_every: 1000  # steps between checkpoints (training resumes from the last)
    log_every: 100  # steps between log lines
    seed: 0  # training seed: initial weights, a random-init encoder's weights and the batch order
    device: auto  # auto | cpu | cuda
    progress: true  # tqdm bar while training
  val_fraction: 0.0  # held-out fraction of the training episodes (0: train on all)

plugins: []  # modules imported first: outside code that registers objectives, heads, encoders (docs/extending.md)

hydra:
  output_subdir: null  # Hydra writes no .hydra/ before the checks; the run writes it once it has started cleanly (r900ssl.cli.record_hydra_files)
  run:
    dir: ${output}/.hydra/${now:%Y%m%d-%H%M%S}  # Hydra's own logs, inside the run folder
  job:
    chdir: false  # paths stay relative to where the command was started
