# python -m r900ssl.export format=lerobot|robomimic input=<episode files|dir> output=<dir or .hdf5>
defaults:
  - _self_
  - override hydra/job_logging: r900  # r900ssl/configs/hydra/job_logging/r900.yaml: the console, no library chatter

format: ???  # lerobot (v3.0 folder: parquet + mp4 + meta) | robomimic (one HDF5 file)
input: ???  # r900ssl episode files: an .hdf5, a directory of them, or a list (demos, Paradigm-I collections)
output: ???  # lerobot: the dataset folder to create; robomimic: the .hdf5 file to create
only_success: false  # export successful episodes only (false keeps every episode with its success label)
overwrite: false  # replace an existing output instead of stopping with an error
lerobot:
  fps: 10  # frame rate written to info.json and the videos (the simulator runs at 10 Hz)
  cameras: [top, bottom]  # cameras exported as observation.images.<camera> (those the episodes store)
  robot_type: r900ssl_sim  # info.json robot_type
  codec: libx264  # video codec (PyAV encoder name); LeRobot records with libsvtav1, any codec it decodes works
robomimic:
  val_fraction: 0.1  # share of demos listed in mask/valid (the rest in mask/train)
  split_seed: 0  # seed of that split

hydra:
  output_subdir: null  # no .hydra/ folder for an export
  run:
    dir: .  # no outputs/<date>/ folders for an export
