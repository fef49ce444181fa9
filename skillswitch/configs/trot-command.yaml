# The trot with a speed command (`skillswitch train trot --config "$(skillswitch recipes trot-command)"`):
# trot-stage1.yaml trains first (into OUT/init-run), then trot.yaml's second stage (yaw-rate tracking
# weighted 0.4) for 1e5 env steps with a forward-speed command in [0, 0.8] m/s beside a yaw-rate
# command widened to [-2, 2] rad/s, both drawn per episode.  The shipped trot runs only at 0.8 m/s
# and turns at most 0.93 rad/s, so the composite laps a near goal abeam on a 0.9 m circle and never
# reaches it; commanded to 0 m/s this one turns on the spot (docs/experiments.md, "near goals and
# turning on the spot").  The new speed-command entry starts with zero weights.
# Speed tracking weighted 0.34 instead of the trot's 0.17: at 0.17 the second stage kept the
# pattern and ran short of its command, over the 0.2 m/s bar on some seeds (docs/experiments.md,
# "the trot's speed command").
extends: trot.yaml
task:
  yaw_rate_command_range: [-2.0, 2.0]
  speed_command_range: [0.0, 0.8]
  weights:
    velocity: 0.34
