# python -m r900ssl.saliency policy_path=<policy.pt> demos=<episodes>   (docs/saliency.md)
defaults:
  - _self_
  - override hydra/job_logging: r900  # r900ssl/configs/hydra/job_logging/r900.yaml: the console, no library chatter
policy_path: null  # policy checkpoint (r900ssl.train_policy output) whose encoder + head are explained
encoder_only: null  # instead of a policy: an encoder name (random init) or an exported encoder file (explains its feature norm)
demos: ???  # episode file or folder of .hdf5 episodes whose frames are explained
episode: 0  # which episode: index in sorted order, or its name
frames: 4  # evenly spaced frames of the episode shown in the grid
steps: null  # explicit frame indices (a list) instead of `frames`
camera: top  # camera whose frames are explained (the policies see the top camera)
component: all  # scalar explained: all (mean of the 5 action-component maps), norm, x, y, z, yaw, gripper
postprocess: fullgrad  # map normalisation: fullgrad (official: per term) or gradcam (pytorch-grad-cam: per channel)
ddim_steps: 10  # Diffusion Policy: DDIM steps of the deterministic sample that is differentiated
seed: 0  # Diffusion Policy: seed of that sample's fixed initial noise
task_area: true  # replay the episode in the simulator to get cube+gripper masks and the task-area share
replay_tolerance: 3.0  # max mean |pixel difference| (0..255) between stored and replayed frames to trust the masks
output: saliency.png  # PNG grid path; saliency.json is written in the same folder
video: false  # also write <output stem>.mp4: overlays over the whole episode
video_stride: 1  # explain every n-th step in the video
fps: 10  # video frame rate (the cell runs at 10 Hz)
alpha: 0.5  # heat-map opacity in the overlays
device: cpu  # torch device for the model

plugins: []  # modules imported first: outside code that registers objectives, heads, encoders (docs/extending.md)

hydra:
  run:
    dir: .  # no Hydra output folder: results go where `output` says
  output_subdir: null  # do not write .hydra/ next to the results
