# Paradigm II target task (paper Sec. III-B): red to the centre, then green on red.
name: stack_extended  # task id (r900ssl/StackExtended-v0)
gripper_max_gap: 0.05  # m, finger gap when fully open
