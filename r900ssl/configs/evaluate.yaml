# python -m r900ssl.evaluate policy_checkpoint=<run>/policy.pt task=stack_two_layer n_rollouts=20 workers=2
# PE on held-out demonstrations and success rates over seeded rollouts (R900 Sec. IV-C; docs/policies.md).
defaults:
  - _self_
  - task: stack_two_layer  # r900ssl/configs/task/<name>.yaml: stack_two_layer (grasp, stack) | stack_extended (S_grasping, S_one, S_two)
  - override hydra/job_logging: r900  # r900ssl/configs/hydra/job_logging/r900.yaml: the console, no library chatter

policy_checkpoint: ???  # a policy.pt written by python -m r900ssl.train_policy
n_rollouts: 20  # rollouts from varied starts (R900: 20 per policy)
workers: 2  # rollout worker processes; 0 = in this process
seed: 0  # draws the rollout seeds, hence the cube start positions (same seed = same starts)
image_size: null  # simulator render size (px); null = the demonstrations' frame size recorded in the checkpoint
max_steps: null  # control steps per rollout; null = the task's default
rollouts: true  # run the success evaluation (false: PE only)
start_method: forkserver  # worker start: forkserver (torch imported once) | spawn | fork
env_factory: r900ssl.sim:make_env  # module:function building the simulator (bring your own environment)
video:
  save: false  # write mp4 videos of rollouts to run_dir/videos
  n: 3  # how many rollouts (the first n) get a video
pe:
  enabled: true  # compute PE on held-out demonstrations
  episodes: null  # held-out demonstrations; null = the validation split recorded in the checkpoint
  batch_size: 256  # windows per batch
data:  # how to read pe.episodes when it is a LeRobot folder or a robomimic file (docs/data.md)
  format: auto  # auto | r900 | lerobot | robomimic; with pe.episodes=null: the format the policy was trained on
  keys:  # key map; null entries = the key map recorded in the policy checkpoint
    top: null  # camera key, e.g. observation.images.front or agentview_image
    proprio: null  # state keys concatenated into proprio
    actions: null  # action key
run_dir: ${hydra:runtime.output_dir}  # results.json, results.md, success_map.png, videos/ = Hydra's output dir (below)

plugins: []  # modules imported first: outside code that registers objectives, heads, encoders (docs/extending.md)

hydra:
  output_subdir: null  # Hydra writes no .hydra/ before the checks; the run writes it once it has started cleanly (r900ssl.cli.record_hydra_files)
  run:
    dir: ${r900.run_dir:${r900.folder_of:${oc.select:policy_checkpoint,null},outputs/evaluate}/eval_${task.name}_seed${seed}}  # <policy folder>/eval_<task>_seed<seed>; run_dir=X or hydra.run.dir=X moves it
  sweep:
    dir: runs/eval/multirun  # -m: every job's results folder is a sub-folder of this one
    subdir: ${hydra.job.num}_${task.name}_seed${seed}  # e.g. 0_stack_two_layer_seed0
