# Run config for `skillswitch train trot --config "$(skillswitch recipes trot)"`, from scratch in two stages
# of 1e5 env steps each: stage 1 (trot-stage1.yaml, the pattern and the speed) trains into
# OUT/init-run first; this stage 2 starts from it and weights yaw-rate tracking 0.4 instead of
# 0.15.  In one stage of 2e5 steps at 0.15 the trot turned -0.41 / +0.18 rad/s at turn commands of
# -0.5 / +0.5; in two stages, -0.46 / +0.48 (and -0.96 / +0.93 at -1 / +1), contact match 0.89,
# 0.75 m/s, in 10.7 min; training seed 1 0.98, 0.84 m/s (docs/experiments.md, "Training speed").
# Everything else is stage 1's (`extends`).
extends: trot-stage1.yaml
train:
  steps: 100000
  warmup_steps: 0
  init_from: trot-stage1.yaml
task:
  weights:
    yaw_rate: 0.4
