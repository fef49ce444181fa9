# Run config for `skillswitch train gallop --config configs/gallop.yaml`, from scratch: stage 1
# (configs/gallop-stage1.yaml) trains into OUT/init-run first; this stage 2 starts from it,
# weights speed 0.40 instead of 0.17 (stage 1 trades speed for pattern and
# plateaus near 1 m/s), starts the speed curriculum at 1.2 m/s with a 0.4 m/s lead,
# adds a yaw-rate command in [-1, 1] rad/s as a 24th input (zero weights at the start)
# and weights yaw-rate tracking 0.15 instead of 0.068, so the multi-skill stage can steer it.
skill: gallop
train:
  steps: 300000
  num_envs: 8
  epoch_steps: 5000
  warmup_steps: 0
  updates_per_step: 0.5
  updates_per_call: 50
  replay_size: 1000000
  save_replay: true
  seed: 0
  init_from: configs/gallop-stage1.yaml
task:
  name: gallop
  gait: gallop
  gait_period: 0.36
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
  target_speed: 2.5
  velocity_alpha: -4.0
  speed_curriculum_lead: 0.4
  speed_curriculum_start: 1.2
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
    reference_contact: 0.476
  yaw_rate_command_range:
  - -1.0
  - 1.0
sac:
  hidden:
  - 256
  - 256
  batch_size: 128
  lr: 0.0003
  weight_decay: 1.0e-06
  tau: 0.001
  gamma: 0.955
  init_alpha: 0.05
  target_entropy: null
  critic_layernorm: true
  log_std_min: -5.0
  log_std_max: 2.0
