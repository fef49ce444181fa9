# `skillswitch pipeline --out runs/pipeline` runs this file unless --config names another: every shipped policy
# from scratch, one recipe per stage (skillswitch.pipeline.PipelineConfig).  Paths are relative to
# this file.
experts:
  recovery: recovery.yaml
  trot: trot-command.yaml   # two stages: trot-stage1.yaml first, inside the trot's run; a speed command
  pace: pace.yaml
  bound: bound.yaml         # two stages: bound-stage1.yaml first, inside the bound's run
  gallop: gallop.yaml       # two stages: gallop-stage1.yaml first, inside the gallop's run
composite: multiskill-command.yaml   # multiskill.yaml, turning round on the speed-commanded trot
# train-estimator's defaults (215k pairs, 60 epochs)
estimator: null
estimator_pairs: null
report_episodes: 20
video_seconds: 8.0
report_page: true
workers: 2
