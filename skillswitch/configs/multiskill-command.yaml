# The composite over experts whose trot takes a speed command (trot-command.yaml): multiskill.yaml,
# but every band asks for the trot while the goal lies more than 90 deg off the heading.  Slowed to
# 0 m/s there by the goal task's speed command, that trot turns on the spot at up to 1.8-2.0 rad/s,
# where the bound turns at 0.72 and the gallop at 0.04 while running (docs/experiments.md,
# "near goals and turning on the spot").
extends: multiskill.yaml
goal:
  turn_heading_deg: 90.0
  # a fifth of the training episodes with their goal within 2 m: on U(0, 15) m alone two composites
  # stood 0.6 m short of goals beside or behind them, the recovery expert leading (evaluations and the
  # search still draw every goal from U(0, 15) m)
  near_goal_fraction: 0.2
  near_goal_distance_m: 2.0
  # each fall costs 10, not multiskill.yaml's 3: at 3 this composite fell more often, most of all
  # just after a gait change (docs/experiments.md, "a from-scratch pipeline on training seed 3,
  # with a fall cost of 10")
  fall_penalty: 10.0
switch:
  # x1 at least 1 m, a near band of at least 0.5 m beyond the 0.5 m that counts as reached: the search
  # on the three-stage trot's composite ended at x1 = 0.51 m, where the trot led only 0.44-0.55 of the
  # few near-band steps (the bar is 0.6); at x1 = 1.04 the two-stage trot's composite's trot led 0.99
  search_bounds: [1.0, 10.0]
