# Run config for `skillswitch train gallop --config configs/gallop.yaml`, from scratch: stage 1
# (configs/gallop-stage1.yaml) trains into OUT/init-run first; this stage 2 starts from it,
# weights speed 0.40 instead of 0.17 (stage 1 trades speed for pattern and
# plateaus near 1 m/s), starts the speed curriculum at 1.2 m/s with a 0.4 m/s lead,
# adds a yaw-rate command in [-1, 1] rad/s as a 24th input (zero weights at the start)
# and weights yaw-rate tracking 0.15 instead of 0.068, so the multi-skill stage can steer it.
# Everything else is stage 1's (`extends`).
extends: gallop-stage1.yaml
train:
  steps: 300000
  warmup_steps: 0
  init_from: configs/gallop-stage1.yaml
task:
  speed_curriculum_lead: 0.4
  speed_curriculum_start: 1.2
  yaw_rate_command_range: [-1.0, 1.0]
  weights:
    velocity: 0.4
    yaw_rate: 0.15
