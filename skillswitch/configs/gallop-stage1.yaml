# Stage 1 of the gallop recipe (`gallop.yaml` runs it first, into OUT/init-run): the pattern,
# from scratch, 1e5 env steps at 0.3 updates per env step.  Sections: train (the loop), task
# (skillswitch.tasks.TaskConfig), sac (skillswitch.learn.sac.SACConfig).
# Paper defaults but lr 1e-3 and tau 5e-3 (the paper's 3e-4 and 1e-3 need ~3x the updates): batch
# 128, weight decay 1e-6, gamma 0.955, 5000 env steps per epoch.  LayerNorm critics (docs/design.md,
# "SAC budgets").  init_alpha 0.05: rewards are at most ~1 per step, so alpha = 1 would let the
# entropy bonus swamp them for the ~10k updates auto-tuning needs.
# The contact term weighted 0.95 instead of Table 2's 0.476 and speed 0.40 instead of 0.17: with
# both at Table 2's weights the gallop learned its pattern only in 400k steps; in one stage with
# speed first (0.8) it ran fast and unclassified (docs/experiments.md, "Training speed").
# A yaw-rate command in [-1, 1] rad/s (tracking weighted 0.15) lets the multi-skill stage steer it.
# The transverse gallop at duty 0.35, not gaits.py's 0.4: at full speed the trained gallops keep
# each foot down for less than 0.4 of the stride, so the all-four match against 0.4 stayed under
# its bar (docs/experiments.md, "the gallop's contact match").
# The pattern's feet down observed beside the clock (observe_desired_contact): the all-four contact
# term pays only steps where every foot is right, and from the clock alone two of five tuning seeds
# settled into a lopsided gallop under the match and speed bars (docs/experiments.md, "the gallop's
# lopsided seeds").
skill: gallop
train:
  steps: 100000
  num_envs: 8
  epoch_steps: 5000
  warmup_steps: 5000
  updates_per_step: 0.3
  updates_per_call: 50
  replay_size: 1000000
  save_replay: true
  seed: 0
task:
  name: gallop
  gait: gallop
  gait_period: 0.36
  gait_duty: 0.35
  random_initial_phase: true
  episode_steps: 250
  reset: standing
  reset_joint_noise: 0.05
  drop_height: 0.5
  settle_s: 1.0
  terminate_on_fall: true
  fall_tilt_deg: 60.0
  friction: 1.0
  friction_range:
  - 0.5
  - 1.0
  payload_range: null
  push_force: 0.0
  push_duration_s: 0.1
  push_interval_s: 2.0
  action_scale:
  - 0.6
  - 1.2
  - 0.9
  base_height_target: 0.25
  foot_swing_height: 0.08
  target_speed: 2.5
  velocity_alpha: -4.0
  speed_curriculum_lead: 0.4
  speed_curriculum_start: 0.5
  speed_cap: 4.0
  per_foot_contact_reward: false
  observe_desired_contact: true
  weights:
    orientation: 0.068
    height: 0.068
    velocity: 0.4
    torque: 0.017
    joint_velocity: 0.017
    body_contact: 0.048
    foot_contact: 0.0
    foot_placement: 0.034
    swing_stance: 0.034
    yaw_rate: 0.15
    reference_contact: 0.95
  yaw_rate_command_range:
  - -1.0
  - 1.0
sac:
  hidden:
  - 256
  - 256
  batch_size: 128
  lr: 0.001
  weight_decay: 1.0e-06
  tau: 0.005
  gamma: 0.955
  init_alpha: 0.05
  target_entropy: null
  critic_layernorm: true
  log_std_min: -5.0
  log_std_max: 2.0
