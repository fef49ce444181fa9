# Run config for `skillswitch train-multiskill --experts policies --config <this file>`.
# Sections: train (the loop), goal (skillswitch.tasks.goal.GoalConfig), sac (SACConfig),
# composite (gating network), switch (CMA-ES, skillswitch.learn.switching.SwitchSearchConfig).
# One RL iteration = one epoch: 1000 steps on 8 robots is half a 10 s episode per robot.
# From scratch in one run: the gating network observes its thresholds and trains on every feasible
# pair (each episode's drawn uniformly), then CMA-ES searches the trained policy, fixed, on one set
# of episodes until it converges (docs/design.md, "Switch discovery": a search during training
# moved to the trot everywhere before the gating network had learned the gallop).  What each choice
# below was measured against is in docs/experiments.md, "The composite".
train:
  steps: 400000
  num_envs: 8
  epoch_steps: 1000
  # the experts already walk: no random-action warmup, learning starts with the first batch
  warmup_steps: 0
  updates_per_step: 0.5
  updates_per_call: 50
  replay_size: 1000000
  save_replay: true
  seed: 0
goal:
  goal_distance_max: 15.0
  goal_angle_max_deg: 180.0
  episode_steps: 250
  fallen_start_prob: 0.2
  # r_g scaled to [0, 1]: with the paper's raw r_g (up to 76 a step) the contact term never
  # chose a gait (docs/design.md, "goal reward scale")
  normalized_goal_reward: true
  # speed towards the goal paid linearly: with v^2 / cap^2 a composite on the pipeline's experts
  # stood still (the recovery expert leading) short of 8 of 20 goals at (2, 5)
  goal_speed_power: 1.0
  # all four feet down on the goal, not the paper's trot: a trot that runs at 0.8 m/s can only
  # honour a trot there by circling the goal.  Half the 0.5 m that counts as reached: at 0.5 the
  # robot stopped as soon as the standing reward began, 0.33-0.61 m away
  stand_at_goal_m: 0.25
  # each fall (down after 0.5 s on its feet) costs 3, ~7 steps of reward: in the paper's r a fall
  # costs only the steps it loses, and the composite stumbled at the bound -> trot switch
  fall_penalty: 3.0
  # the gating network sees each episode's (x1, x2): blind to them, it hears of a candidate only
  # through K updates and the fitness is noise
  observe_thresholds: true
  # the far band asks for the bound while the goal lies more than 90 deg off the heading: the bound
  # turns the robot round on the spot, the gallop steers (-0.55..+0.41 rad/s) to goals within 90 deg
  # (at 45 deg the bound turned the robot to only three quarters of the far goals)
  gallop_heading_deg: 90.0
  # the contact term at 0.4, r_g at 0.4: at 0.2 / 0.6 the bound stood in for the gallop in the
  # far band (0.23-0.56 of its steps); at 0.4 / 0.4 every band is followed
  weight_goal: 0.4
  weight_contact: 0.4
  weight_rest: 0.2
composite:
  gating_hidden: [256, 256]
  weighting: product
  # a first run without it put pace first everywhere for 176k steps
  expert_exploration: 0.3
  exploration_segment_s: [1.0, 3.0]
switch:
  # paper: population 50, sigma 1 m, start (2, 5), bounds [0, 15], a generation per 20 RL
  # iterations, fitness -sum r_g, each candidate trained before it is scored
  population: 6
  sigma0: 1.0
  x0: [2.0, 5.0]
  # training episodes' thresholds: x1 at least 0.5 m, x2 at most 12 m, so the trot keeps a near
  # band beyond the 0.5 m that counts as reached and the gallop a far band of at least 3 m
  bounds: [0.5, 12.0]
  # the search's: x2 at most 10 m, a far band of at least 5 m.  Every objective measured rises or
  # is flat up to x2 = 12 (the gallop costs more work per metre than the bound and saves 0.2-0.3 s
  # a trip), but a far band of 12-15 m is mostly the first turn to a goal: there the gallop led
  # 0.54-0.59 of it and 0.87-0.88 of the goals ahead were reached, against 0.73-0.78 and 0.95-1.00
  # at x2 = 9.75-10.  A bound the bars set, not one the search found
  search_bounds: [0.5, 10.0]
  schedule: after_training
  generations: 25
  stop_std: 0.15
  # ours (docs/design.md, "CMA-ES fitness"): the gating network observes its thresholds, so a
  # candidate is the trained policy told them, on E episodes every candidate of every generation
  # shares: one fixed landscape, which CMA-ES converges on
  candidate_fitness: rollout
  eval_episodes: 64
  fixed_episodes: true
  # the time to the goal with its work priced (0.1 s per m g x 1 m), the biology's least energy per
  # distance traded against getting there (docs/design.md, "Switch discovery").  On a trained
  # composite's landscape r_g and r_task are flat over x1 1.4-4 m and x2 7.5-12 m, r_g_energy's best x1 is 3 m
  # (goals ahead reached 0.88-0.90: the trot is cheap and slow), time_to_goal's is 0.5 m (no near
  # band: the trot only costs time); time_energy's is 1.375 m for every price from 0.05 to 0.3 s
  fitness: time_energy
  # the bound's band at least 2 m wide: on the shipped composite the bound led 0.19-0.49 of the
  # steps of mid bands 0.6-1.5 m wide (the gating hands over more slowly than the robot crosses them)
  min_gap: 2.0
  common_random_numbers: true
  # every training episode's thresholds uniform over the feasible pairs (x2 - x1 >= min_gap)
  train_uniform_fraction: 1.0
  executor: process
  workers: 2
sac:
  hidden: [256, 256]
  batch_size: 128
  # the experts' learner (docs/design.md, "SAC budgets"): the paper's 3e-4 and 1e-3 need ~3x the updates
  lr: 0.001
  weight_decay: 1.0e-06
  tau: 0.005
  gamma: 0.955
  init_alpha: 0.05
  critic_layernorm: true
