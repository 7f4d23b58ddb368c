# python -m r900ssl.generate task=<stack_two_layer|stack_extended|push> actor=<...> episodes=N out=DIR
defaults:
  - task: stack_two_layer  # the cell's task (r900ssl/configs/task/*.yaml)
  - _self_
  - override hydra/job_logging: r900  # r900ssl/configs/hydra/job_logging/r900.yaml: the console, no library chatter

actor: expert  # expert (demos) | random_grasp (subtask i, S1) | random_stack (subtask ii, S4) | pusher (task=push)
episodes: 10  # episodes to make (episode k uses seed `seed + k`)
seed: 0  # base seed
out: outputs/sim/${task.name}_${actor}  # output directory (episode files or frame shards)
workers: 1  # parallel processes (spawned; one OpenGL context each)
chunk: 10  # episodes per output file (the unit of resumption: finished files are skipped)
image_size: 128  # px, both cameras (square)
cameras: [top, bottom]  # recorded cameras; the detector label needs bottom
max_steps: null  # control steps per episode (null: the task's default)
stage_label: demo  # the `stage` attribute stored with every episode (e.g. demo, S1, S4)
progress: true  # tqdm progress bar

expert:
  noise: 0.0008  # m, std of each waypoint's error (demonstrations vary like a person's)
  max_retries: 2  # re-grasp attempts after a failed grasp
  grasp_yaw: align  # align: turn the hand to the cube's yaw before a grasp (the paper's demonstrations) | keep: never turn; the closing fingers square the cube up (with hold_gap >= 0.026)
  hold_gap: 0.018  # m, how far the hand opens to grasp and to release (cube + 8 mm; 0.026 fits the cube at any yaw)
  pace: [0.75, 1.15]  # range of each demonstration's speed factor (like people's); [1,1]: every demonstration at the same speed
  execution_noise: 0.0  # m, std of a DART-style (x, y) disturbance of the executed command; the recorded action stays the expert's (0: none)
  execution_corr: 0.9  # step-to-step correlation of that disturbance (AR(1); 0: independent every step)
  stop_after_grasp: false  # true: grasp-only demonstrations (task=stack_two_layer): the expert stops once it holds the green cube, and episodes are judged on the grasp subtask

random_grasp:
  sample_half: 0.05  # m, pick-ups uniform in |x|,|y| <= this (the cube start square; see docs/sim.md)
  yaw: fixed  # fixed (0) | random
  exclusion_radius: 0.03  # m, no pick-up this close to the red cube (paper Sec. V-B)

random_stack:
  region: near_red  # near_red (disc around the red cube) | workspace (the cube start square)
  radius: 0.042  # m, disc radius for near_red (calibrated to the paper's ~2 %; docs/sim.md)
  z_range: [0.015, 0.03]  # m, release height of the held cube's centre (resting on red .. travel height)

pusher:
  push_z: 0.0075  # m, fingertip height while pushing

plugins: []  # modules imported first: outside code that registers objectives, heads, encoders (docs/extending.md)

hydra:
  output_subdir: null  # Hydra writes no .hydra/ before the checks; the run writes it once it has started cleanly (r900ssl.cli.record_hydra_files)
  run:
    dir: outputs/hydra/generate/${now:%Y-%m-%d_%H-%M-%S}  # Hydra's own logs (data go to `out`)
