# Paradigm I (paper Sec. III-A): grasp the green cube, stack it on the red one.
name: stack_two_layer  # task id (r900ssl/StackTwoLayer-v0)
gripper_max_gap: 0.05  # m, finger gap when fully open (a 50 mm stroke, like a Robotiq Hand-E)
