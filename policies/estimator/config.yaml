policies: runs/pipeline-c/policies
train:
  pairs: 215000
  robots: 16
  validation_robots: 2
  push_force: 50.0
  friction_range:
  - 0.5
  - 1.0
  hidden:
  - 256
  - 256
  epochs: 60
  batch_size: 1024
  lr: 0.001
  weight_decay: 0.0005
  seed: 0
sensors:
  gyro_noise: 0.05
  gyro_bias: 0.02
  gravity_noise: 0.02
  joint_pos_noise: 0.005
  joint_vel_noise: 0.3
  delay_steps: 0
