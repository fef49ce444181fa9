# Stage 1 of the bound recipe (`bound.yaml` runs it first, into OUT/init-run): the pattern
# and the speed, from scratch, 1e5 env steps at 0.5 updates per env step.  Sections: train (the
# loop), task (skillswitch.tasks.TaskConfig), sac (skillswitch.learn.sac.SACConfig).
# Paper defaults but lr 1e-3 and tau 5e-3 (the paper's 3e-4 and 1e-3 need ~3x the updates):
# batch 128, weight decay 1e-6, gamma 0.955, 5000 env steps per epoch.  LayerNorm critics
# (docs/design.md, "SAC budgets").  init_alpha 0.05: rewards are at most ~1 per step, so alpha = 1
# would let the entropy bonus swamp them for the ~10k updates auto-tuning needs.
# The contact term weighted 0.95 instead of Table 2's 0.476: at 0.476 the bound's pattern came last
# (contact match 0.59 at 2e5 steps; 0.78 after 600k), at 1.5 the speed did (0.56 m/s).  Speed
# weighted 0.40 instead of 0.17: at 0.17 the bound traded speed for pattern and plateaued near
# 0.8 m/s.  Against control-rate chatter the previous action is observed and the action-rate term
# weighted 0.4.  A yaw-rate command in [-1, 1] rad/s, tracked at weight 0.15 here; stage 2 weights
# it 0.4 so that the multi-skill stage can steer the bound (docs/experiments.md, "Training speed").
# The pattern's feet down observed beside the clock (observe_desired_contact) and 0.5 updates per env
# step instead of 0.3: the match is counted at the policy steps, and from the clock alone the feet's
# stances straddled the steps, the rear pair's always one step short, and tuning seeds scattered
# around the match bar; observing the pattern, each stance lands on the steps (docs/experiments.md,
# "the bound's match is counted in whole steps").
skill: bound
train:
  steps: 100000
  num_envs: 8
  epoch_steps: 5000
  warmup_steps: 5000
  updates_per_step: 0.5
  updates_per_call: 50
  replay_size: 1000000
  save_replay: true
  seed: 0
task:
  name: bound
  gait: bound
  gait_period: 0.4
  gait_duty: null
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
  target_speed: 1.4
  velocity_alpha: -6.0
  speed_curriculum_lead: 0.3
  speed_curriculum_start: 0.4
  speed_cap: 4.0
  per_foot_contact_reward: false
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
    action_rate: 0.4
  yaw_rate_command_range:
  - -1.0
  - 1.0
  observe_previous_action: true
  observe_desired_contact: true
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
