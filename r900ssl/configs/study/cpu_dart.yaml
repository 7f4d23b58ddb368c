# @package _global_
# cpu_seeds with DART-style demonstrations: the expert's executed (x, y) is disturbed by 2 mm (AR(1), step
# correlation 0.9) while each demonstration records the expert's own command, so the demonstrations show
# the way back from where a policy's errors put the arm (docs/findings.md, "DART"). Everything else
# is cpu_seeds': frames, MoCo encoder, 400 demonstrations, recipe, four training seeds a row, 50 rollouts
# per seed from the full start distribution.
defaults:
  - cpu_seeds
  - _self_

name: cpu_dart
demos:
  overrides:  # cpu_seeds' demonstrator (a list is replaced whole), then the disturbance
    - expert.grasp_yaw=keep
    - expert.hold_gap=0.026
    - expert.pace=[1.0,1.0]  # every demonstration at the same speed (a one-step policy cannot see a demonstration's pace)
    - expert.execution_noise=0.002  # DART: the executed (x, y) drifts off the plan by 2 mm (AR(1), corr 0.9); the demonstration records the expert's command
