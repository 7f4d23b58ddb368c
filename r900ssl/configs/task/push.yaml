# Random-exploration video (paper Sec. III-B): the gripper pushes balls and cubes at random.
name: push  # task id (r900ssl/PlanarPush-v0)
gripper_max_gap: 0.05  # m, finger gap when fully open
steps_per_episode: 300  # control steps (10 Hz) per pushing episode, then the scene is re-scattered
objects:  # [shape, colour, size (m)]
  - [cube, red, 0.01]
  - [cube, green, 0.01]
  - [cube, blue, 0.01]
  - [ball, yellow, 0.012]
  - [ball, orange, 0.012]
  - [ball, purple, 0.012]
shard_cameras: [top]  # cameras written to the frame shards (the pre-training view)
frames_per_shard: 1000  # frames per webdataset shard
jpeg_quality: 90  # JPEG quality of the shard frames
