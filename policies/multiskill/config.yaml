experts: policies
expert_sha256:
  recovery: 294e9d4e64966c242b4b072663b1f47cf30c5b0794337f3f14fc74e81f37146f
  trot: cb6bee9495f0fa36993fdebfc99c67edc76ec7330da146bfecf7b45ebac915ef
  pace: 220abb27bc7a1cf0f9825277ba006648743596e28e9090fb09a7302bc01b5721
  bound: 25c3607b51a06e6523106491d9a3693902c1d845aa75e20f575e7e2431530fbc
  gallop: 5e0beeadd224544ffa962039cda25f68ea9c4f358e46a877f5c75af842e641d6
train:
  steps: 1000000
  num_envs: 8
  epoch_steps: 1000
  warmup_steps: 0
  updates_per_step: 0.5
  updates_per_call: 50
  replay_size: 1000000
  save_replay: true
  seed: 0
  init_from: runs/multiskill-t
goal:
  goal_distance_max: 15.0
  goal_angle_max_deg: 180.0
  x1: 2.0
  x2: 5.0
  episode_steps: 250
  fallen_start_prob: 0.2
  reset_joint_noise: 0.05
  friction: 1.0
  push_force: 0.0
  push_duration_s: 0.1
  push_interval_s: 2.0
  base_height_target: 0.25
  foot_swing_height: 0.08
  speed_cap: 4.0
  normalized_goal_reward: true
  stand_at_goal_m: 0.25
  fall_penalty: 3.0
  observe_thresholds: true
  weight_goal: 0.6
  weight_contact: 0.2
  weight_rest: 0.2
  action_scale:
  - 0.6
  - 1.2
  - 0.9
  turning_experts:
  - trot
  - pace
  - bound
  - gallop
  previous_action_experts:
  - pace
  - bound
  turn_gain: 4.0
  turn_rate_max: 1.0
  clocks:
    trot:
      pattern: trot
      period: 0.4
      duty: 0.5
    pace:
      pattern: pace
      period: 0.4
      duty: 0.5
    bound:
      pattern: bound
      period: 0.4
      duty: 0.4
    gallop:
      pattern: gallop
      period: 0.36
      duty: 0.4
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
  matmul_dtype: float32
composite:
  gating_hidden:
  - 256
  - 256
  weighting: product
  expert_exploration: 0.3
  exploration_segment_s:
  - 1.0
  - 3.0
switch:
  population: 50
  sigma0: 1.0
  x0:
  - 2.0
  - 5.0
  bounds:
  - 0.0
  - 15.0
  rl_iterations_per_generation: 20
  candidate_updates: 200
  eval_episodes: 4
  fitness: r
  common_random_numbers: true
  min_gap: 0.05
  thresholds_from: mean
  executor: process
  workers: 2
  ray_address: ''
  seed: 0
