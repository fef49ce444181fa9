# Run config for `skillswitch train pace --config "$(skillswitch recipes pace)"`: one stage, from scratch,
# 2e5 env steps at 0.6 updates per env step (docs/experiments.md, "Training speed": no falls,
# classified pace, contact match 0.83-0.91 on training seeds 0-2, 117k updates in 14.3-16.8 min).
# Sections: train (the loop), task (skillswitch.tasks.TaskConfig), sac (skillswitch.learn.sac.SACConfig).
# Paper defaults but lr 1e-3 and tau 5e-3 (the paper's 3e-4 and 1e-3 need ~3x the updates):
# batch 128, weight decay 1e-6, gamma 0.955, 5000 env steps per epoch.  At 0.3 updates per env
# step the pace's contact match scattered from 0.49 to 0.83 over recipes and seeds; at 0.6 it is
# 0.83-0.84.  LayerNorm critics (docs/design.md, "SAC budgets").  init_alpha 0.05: rewards are at
# most ~1 per step, so alpha = 1 would let the entropy bonus swamp them for the ~10k updates
# auto-tuning needs to bring it down.
# Against control-rate chatter (stance feet tapping at 12.5 Hz, knee targets flipping
# sign every 40 ms): the previous action is observed, the action-rate term weighted
# 0.2 and the action's second difference penalised (action_acceleration 0.01): with the
# action rate alone some training seeds still chattered, and a heavier action rate made
# others stand still; the second difference charges chatter and hardly a stride
# (docs/experiments.md, "the pace's chatter").  A yaw-rate command in [-1, 1] rad/s
# (tracking weighted 0.15) lets the multi-skill stage steer it.
skill: pace
train:
  steps: 200000
  num_envs: 8
  epoch_steps: 5000
  warmup_steps: 5000
  updates_per_step: 0.6
  updates_per_call: 50
  replay_size: 1000000
  save_replay: true
  seed: 0
task:
  name: pace
  gait: pace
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
  target_speed: 0.8
  velocity_alpha: -8.0
  speed_curriculum_lead: 0.3
  speed_curriculum_start: 0.3
  speed_cap: 4.0
  per_foot_contact_reward: false
  weights:
    orientation: 0.068
    height: 0.068
    velocity: 0.17
    torque: 0.017
    joint_velocity: 0.017
    body_contact: 0.048
    foot_contact: 0.0
    foot_placement: 0.034
    swing_stance: 0.034
    yaw_rate: 0.15
    reference_contact: 0.476
    action_rate: 0.2
    action_acceleration: 0.01
  yaw_rate_command_range:
  - -1.0
  - 1.0
  observe_previous_action: true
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
