# Run config for `skillswitch train bound --config "$(skillswitch recipes bound)"`, from scratch in two stages
# of 1e5 and 1.5e5 env steps: stage 1 (bound-stage1.yaml, the pattern and the speed) trains into
# OUT/init-run first; this stage 2 starts from it and weights yaw-rate tracking 0.4 instead of
# 0.15, with the speed curriculum starting at 1.0 m/s.  In one stage of 2e5 steps at 0.15 the bound
# hardly turned (-0.21 / -0.08 rad/s at turn commands of -0.5 / +0.5), and at 0.4 from the start
# it turned but lost pattern and speed (contact match 0.69, 1.03 m/s); in two stages it keeps both
# and turns (docs/experiments.md, "Training speed").  Speed weighted 0.6 instead of 0.4 and 1.5e5
# steps: observing its pattern at 0.5 updates per step, the bound held the pattern and ran slow
# (docs/experiments.md, "the bound's match is counted in whole steps").  125k updates in all.
# Everything else is stage 1's (`extends`).
extends: bound-stage1.yaml
train:
  steps: 150000
  warmup_steps: 0
  init_from: bound-stage1.yaml
task:
  speed_curriculum_start: 1.0
  weights:
    yaw_rate: 0.4
    velocity: 0.6
