experts: runs/pipeline-c/policies
expert_sha256:
  recovery:
    policy.npz: d77224891534cea8dea7607ec5d4052ab830ccb8aea97b6ac5fee8c24677474d
    policy.json: 1102e315035438994cd0ec32fff4a361bcacb5ed835e1002b4a9518b45d9f610
  trot:
    policy.npz: 22a3ceae24d2d76dd55d8229481dbe431e4582fcabc5e711cbbb189880437e2d
    policy.json: 4c72f1ac8b39afca74068c0aa5dd0cb34e206941a87f177d7dbe7e75934d76b2
  pace:
    policy.npz: a9b1d7e387cd4ac56e9a50c0a2a1bb5f464c95fddc52f61ce232945c182833f5
    policy.json: 6c8dd55bb851f532e52198d52b36b84ae861fe85cbfd9a2987c075bc5513b766
  bound:
    policy.npz: 3a26d3d390855efe6bfee32d53aac62090103e061410899c1357b337d2f07fcd
    policy.json: f768016c58ed91f5c5f3ffa031f818a9dab89420efc43a1335c4296ca7d22ea3
  gallop:
    policy.npz: 664755684444c38782d3049973437014c263e0bf725ced9af3ea398726d51711
    policy.json: b0280fbb6b6ac9d7630c14eeea8819e219ef3516301a0b4b93b83c2ac38da302
train:
  steps: 400000
  num_envs: 8
  epoch_steps: 1000
  warmup_steps: 0
  updates_per_step: 0.5
  updates_per_call: 50
  replay_size: 1000000
  save_replay: true
  seed: 0
  mirror_fraction: 0.0
  init_from: null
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
  goal_speed_power: 1.0
  stand_at_goal_m: 0.25
  fall_penalty: 3.0
  observe_thresholds: true
  gallop_heading_deg: 90.0
  weight_goal: 0.4
  weight_contact: 0.4
  weight_rest: 0.2
  rest_weights:
    orientation: 0.068
    height: 0.068
    torque: 0.017
    joint_velocity: 0.017
    body_contact: 0.048
    foot_placement: 0.034
    swing_stance: 0.034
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
  population: 6
  sigma0: 1.0
  x0:
  - 2.0
  - 5.0
  bounds:
  - 0.5
  - 12.0
  search_bounds:
  - 0.5
  - 10.0
  rl_iterations_per_generation: 20
  warmup_iterations: 0
  train_std_min: 0.0
  train_uniform_fraction: 1.0
  candidate_updates: 200
  eval_episodes: 64
  fitness: time_energy
  candidate_fitness: rollout
  schedule: after_training
  generations: 25
  stop_std: 0.15
  fixed_episodes: true
  common_random_numbers: true
  min_gap: 2.0
  thresholds_from: mean
  executor: process
  workers: 2
  ray_address: ''
  seed: 0
