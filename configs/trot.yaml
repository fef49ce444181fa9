# Run config for `skillswitch train trot --config configs/trot.yaml`, from scratch: stage 1
# (configs/trot-stage1.yaml) trains into OUT/init-run first; this stage 2 starts from it,
# randomizes friction in [0.5, 1.0], tracks speed with velocity_alpha -8 (stage 1
# used Table 1's -18.42 and ran 0.63 m/s against 0.8),
# adds a yaw-rate command in [-1, 1] rad/s as a 24th input (zero weights at the start)
# and weights yaw-rate tracking 0.15 instead of 0.068, so the multi-skill stage can steer it.
# Everything else is stage 1's (`extends`).
extends: trot-stage1.yaml
train:
  steps: 200000
  warmup_steps: 0
  init_from: configs/trot-stage1.yaml
task:
  friction_range: [0.5, 1.0]
  velocity_alpha: -8.0
  yaw_rate_command_range: [-1.0, 1.0]
  weights:
    yaw_rate: 0.15
