# Run config for `skillswitch train gallop --config "$(skillswitch recipes gallop)"`, from scratch in two stages:
# stage 1 (gallop-stage1.yaml, the pattern, 1e5 env steps) trains into OUT/init-run first; this
# stage 2 starts from it, weights speed 0.8 instead of 0.4, starts the speed curriculum at 1.2 m/s
# and weights yaw-rate tracking 0.6 instead of 0.15: at 0.15 one training seed drifted at 0.49 rad/s
# unasked (docs/experiments.md, "Training speed"), and at 0.3 the gallop did not steer (yaw rate
# within +-0.06 rad/s at commands of +-1), so the composite could only run it straight past goals
# off its heading; at 0.6 it steers over -0.55..+0.41 rad/s (docs/experiments.md, "Training speed").
# Stage 2 runs 1.5e5 env steps: at 1e5 the speed curriculum was still raising the duty-0.35
# gallop's speed, under 2 m/s on some seeds (docs/experiments.md, "the gallop's contact match").
# Everything else is stage 1's (`extends`).
extends: gallop-stage1.yaml
train:
  steps: 150000
  warmup_steps: 0
  init_from: gallop-stage1.yaml
task:
  speed_curriculum_start: 1.2
  weights:
    velocity: 0.8
    yaw_rate: 0.6
