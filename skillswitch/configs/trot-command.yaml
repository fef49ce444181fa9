# Stage 3 of the trot (`skillswitch train trot --config "$(skillswitch recipes trot-command)"`):
# trot.yaml's two stages train first (into OUT/init-run), then 1e5 env steps with a forward-speed
# command in [0, 0.8] m/s beside a yaw-rate command widened to [-2, 2] rad/s, both drawn per episode.
# The shipped trot runs only at 0.8 m/s and turns at most 0.93 rad/s, so the composite laps a near
# goal abeam on a 0.9 m circle and never reaches it; commanded to 0 m/s it can turn on the spot
# (docs/experiments.md, "goals by bearing").  The new speed-command entry starts with zero weights.
extends: trot.yaml
train:
  steps: 100000
  warmup_steps: 0
  init_from: trot.yaml
task:
  yaw_rate_command_range: [-2.0, 2.0]
  speed_command_range: [0.0, 0.8]
