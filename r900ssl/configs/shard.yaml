# python -m r900ssl.shard input=<videos|image folders|episode files|dirs> output=<dir> [options]
defaults:
  - _self_
  - override hydra/job_logging: r900  # r900ssl/configs/hydra/job_logging/r900.yaml: the console, no library chatter

input: ???  # a path or a list of paths: videos (mp4/avi/mov/mkv/webm), image folders, episode files (.hdf5/.h5), or directories holding them
output: ???  # directory that receives frames-%06d.tar shards and index.json
camera: top  # episode files: top | bottom; LeRobot folders: observation.images.<name>; robomimic files: an obs image key (agentview_image; top = its default)
stride: 1  # keep every stride-th frame of each source
resize: 256  # short side of the stored frames in px (aspect kept); null keeps the original size
jpeg_quality: 90  # JPEG quality of the stored frames, 1..100
frames_per_shard: 10000  # samples per shard (the last shard may hold fewer; a skipped input leaves gaps)
workers: 1  # worker processes on this machine (one source at a time each)
part: 0/1  # i/n: run the i-th of n parts of the job (SLURM array: part=$SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT)
strict: false  # true: skip a cut video whole and stop with an error naming the first other corrupt input (default: keep a cut video's decoded frames, skip a corrupt input)
verify: true  # on resume, re-hash completed shards against their sha256 records before trusting them
merge_only: false  # true: only merge the parts' index files into index.json (after all parts finished)
progress: null  # progress bar: null = only on a terminal, true = always, false = never

plugins: []  # modules imported first: outside code that registers objectives, heads, encoders (docs/extending.md)

hydra:
  output_subdir: null  # no .hydra/ folder: the config is recorded in index.json
  run:
    dir: .  # do not create outputs/<date>/ folders for a sharding run
