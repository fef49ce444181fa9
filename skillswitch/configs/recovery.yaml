# Run config for `skillswitch train recovery --config "$(skillswitch recipes recovery)"`: from scratch, 2e5 env
# steps (docs/experiments.md, "Training speed": 20/20 unseen falls recovered in 0.95 s mean, in
# 10.6 min).  Sections: train (the loop), task (skillswitch.tasks.TaskConfig), sac
# (skillswitch.learn.sac.SACConfig).
# Paper defaults but lr 1e-3 and tau 5e-3 (the paper's 3e-4 and 1e-3 need ~3x the updates) and the
# actor and temperature updated on every second update (policy_delay 2: 1.29x the updates/s):
# batch 128, weight decay 1e-6, gamma 0.995, 5000 env steps per epoch, 0.3 updates per env step.
# LayerNorm critics (docs/design.md, "SAC budgets").  init_alpha 0.05: rewards are at most ~1 per
# step, so alpha = 1 would let the entropy bonus swamp them for the ~10k updates auto-tuning needs
# to bring it down.
# foot_placement_alpha -12.79 (Table 1's -51.16 over four feet, i.e. the per-foot mean), the term paid
# in proportion to how upright the trunk is (foot_placement_upright): at Table 1's kernel a training
# seed sat crouched with its feet off the standing pose, where the term pays nothing (docs/design.md,
# "recovery's foot placement"; the runs in docs/experiments.md, "a recovery recipe that stands up").
skill: recovery
train:
  steps: 200000
  num_envs: 8
  epoch_steps: 5000
  warmup_steps: 5000
  updates_per_step: 0.3
  updates_per_call: 50
  replay_size: 1000000
  save_replay: true
  seed: 0
task:
  name: recovery
  gait: null
  gait_period: 0.4
  gait_duty: null
  random_initial_phase: true
  episode_steps: 250
  reset: fallen
  reset_joint_noise: 0.05
  drop_height: 0.5
  settle_s: 1.0
  terminate_on_fall: false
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
  target_speed: 0.0
  speed_cap: 4.0
  per_foot_contact_reward: false
  foot_placement_alpha: -12.79
  foot_placement_upright: true
  weights:
    orientation: 0.189
    height: 0.189
    velocity: 0.114
    torque: 0.076
    joint_velocity: 0.076
    body_contact: 0.083
    foot_contact: 0.083
    foot_placement: 0.189
    swing_stance: 0.0
    yaw_rate: 0.0
    reference_contact: 0.0
sac:
  hidden:
  - 256
  - 256
  batch_size: 128
  lr: 0.001
  weight_decay: 1.0e-06
  tau: 0.005
  gamma: 0.995
  init_alpha: 0.05
  target_entropy: null
  policy_delay: 2
  critic_layernorm: true
  log_std_min: -5.0
  log_std_max: 2.0
