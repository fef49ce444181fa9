"""`skillswitch pipeline`: every policy from scratch, in one resumable run."""
from __future__ import annotations

import argparse

from skillswitch.cli.common import add_command, integer, print_result


def add_commands(sub) -> None:
    from skillswitch.config import describe
    from skillswitch.learn.executors import EXECUTORS
    from skillswitch.pipeline import PipelineConfig

    p = add_command(
        sub, "pipeline", "retrain every policy from scratch: experts, composite with CMA-ES, estimator, reports",
        "Stages: expert/recovery, expert/trot, expert/pace, expert/bound, expert/gallop (train + ship SKILL "
        "into DIR/policies), multiskill (train-multiskill on DIR/policies + ship multiskill), estimator "
        "(train-estimator on DIR/policies + ship estimator), report (report into DIR/report).",
        "DIR/pipeline.json records the run: its commit, config hash, start, and per stage its status, config "
        "hash, seed (the composite's CMA-ES seed too), init_from, env steps, updates and wall-clock, the run's "
        "seed, and the machine's speed at each session's start and end (raw mj_step policy steps/s, fp32 matmul GFLOP/s), by which every time is also given as a reference "
        "machine's of 1,500 raw policy steps/s (reference_wall_clock_s).  kill -9 at any moment and --resume continues: a "
        "finished stage is never retrained; one whose recipe changed is retrained with everything downstream "
        "(announced on one line; its old outputs are moved to DIR/superseded/).  `skillswitch ship pipeline --run DIR` "
        "then ships the finished run into policies/.",
        epilog="config file keys (paths relative to the config file):\n" + describe(PipelineConfig))
    p.add_argument("--out", required=True, help="the run's directory, e.g. runs/pipeline")
    p.add_argument("--config", help="pipeline YAML (default: the installed skillswitch/configs/pipeline.yaml, its recipes beside it)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--executor", choices=EXECUTORS,
                   help="where independent work runs: the five experts (serial: one after another in this process; "
                        "process: `workers` local processes; ray: Ray tasks) and the composite's CMA-ES candidates "
                        "(default: experts serial, candidates as the composite's recipe says)")
    p.add_argument("--ray-address", help="with --executor ray: a running cluster's address ('' starts a local Ray)")
    p.add_argument("--stop-after", metavar="STAGE",
                   help="stop once this stage is done (a stage's name, or experts); --resume goes on from there")
    p.add_argument("--seed", type=integer(0), metavar="S",
                   help="derive every stage's training seed, and the composite's CMA-ES seed, from S and the stage's "
                        "name (numpy SeedSequence of S and the name's bytes; recorded per stage in pipeline.json); "
                        "default: each recipe's own seed.  A run has one seed: --resume takes the run's")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_pipeline)


def _cmd_pipeline(args: argparse.Namespace) -> int:
    from skillswitch.pipeline import run_pipeline

    record = run_pipeline(args.out, args.config, resume=args.resume, executor=args.executor,
                          ray_address=args.ray_address or "", progress_bar=not args.quiet, stop_after=args.stop_after,
                          seed=args.seed)
    return print_result(record, True)
