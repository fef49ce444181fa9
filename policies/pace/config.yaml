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
  mirror_fraction: 0.0
  init_from: null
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
  yaw_rate_command_range:
  - -1.0
  - 1.0
  observe_previous_action: true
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
  n_step: 1
  policy_delay: 1
  actor_start: 0
  critic_layernorm: true
  crossq: false
  critic_hidden: null
  adam_b1: 0.9
  batch_renorm_momentum: 0.99
  batch_renorm_warmup: 100000
  log_std_min: -5.0
  log_std_max: 2.0
  matmul_dtype: float32
