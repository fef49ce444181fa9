# `skillswitch train-multiskill --experts policies --config configs/multiskill-finetune.yaml`:
# the search of configs/multiskill.yaml on a composite that already walks, switches and turns: its
# gating network starts from the shipped one (policies/multiskill; critics fresh, learning alone for
# the first 5000 updates), and CMA-ES starts at once.  From scratch, 400k env steps left the gating
# network preferring the trot everywhere (docs/experiments.md); the shipped one took 1.5M.
extends: multiskill.yaml
train:
  steps: 200000
  init_from: policies/multiskill
sac:
  actor_start: 5000
switch:
  warmup_iterations: 0
