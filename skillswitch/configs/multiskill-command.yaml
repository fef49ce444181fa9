# The composite over experts whose trot takes a speed command (trot-command.yaml): multiskill.yaml,
# but every band asks for the trot while the goal lies more than 90 deg off the heading.  Slowed to
# 0 m/s there by the goal task's speed command, that trot turns on the spot at up to 1.8-2.0 rad/s,
# where the bound turns at 0.72 and the gallop at 0.04 while running (docs/experiments.md,
# "near goals and turning on the spot").
extends: multiskill.yaml
goal:
  turn_heading_deg: 90.0
