# Stage 1 of the trot (straight, no turn command): `skillswitch train trot --config configs/trot.yaml`
# trains it first, into OUT/init-run, and then stage 2 from it.
# Sections: train (the loop), task (skillswitch.tasks.TaskConfig), sac (skillswitch.learn.sac.SACConfig).
# Paper defaults: batch 128, lr 3e-4, weight decay 1e-6, tau 0.001, gamma 0.955,
# 5000 env steps per epoch. LayerNorm critics (docs/design.md, "SAC budgets").
# init_alpha 0.05: rewards are at most ~1 per step, so alpha = 1 would let the entropy
# bonus swamp them for the ~10k updates auto-tuning needs to bring it down.
skill: trot
train:
  steps: 400000
  num_envs: 4
  epoch_steps: 5000
  warmup_steps: 5000
  updates_per_step: 1.0
  updates_per_call: 50
  replay_size: 1000000
  save_replay: true
  seed: 0
task:
  name: trot
  gait: trot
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
  friction_range: null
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
    yaw_rate: 0.068
    reference_contact: 0.476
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
