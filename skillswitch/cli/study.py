"""`skillswitch study`: one pipeline per training seed; `study summary`: the statistics over the seeds."""
from __future__ import annotations

import argparse

from skillswitch.cli.common import add_command, integer, json_option, print_result, quiet_option, subcommands
from skillswitch.errors import SkillswitchError


def add_commands(sub) -> None:
    from skillswitch.study import STUDY_EXECUTORS

    p = add_command(
        sub, "study", "one pipeline per training seed, and (study summary) the statistics over the seeds",
        "`pipeline --seed S` for every seed of --seeds, each into DIR/seed-S/ (its own pipeline.json, stages and "
        "policies), and DIR/study.json: the seeds, the pipeline config and the sha256 of it and of every recipe it "
        "names, each seed's run, status, wall-clock and host, the executor, the start and end; rewritten "
        "atomically as each seed starts and ends.  --resume skips a finished seed and resumes an interrupted one "
        "as pipeline --resume does; a study has one recipe and one set of seeds, and resuming with others is "
        "refused.  --executor ray: each seed is one Ray task asking for the CPUs a pipeline uses (its config's "
        "workers), so each seed runs on a node of its own (DIR on a file system the nodes share).  A seed whose "
        "run fails is recorded with its error; the others go on, and the study then exits non-zero.",
        "`study summary DIR` evaluates every finished seed and gives, per metric, the per-seed values, mean, IQM "
        "and 95% stratified-bootstrap interval, and each bar's pass or fail per seed.")
    p.add_argument("--seeds", metavar="S,S,...", help="the training seeds, distinct integers >= 0, e.g. 0,1,2,3,4")
    p.add_argument("--out", metavar="DIR", help="the study's directory, e.g. runs/study")
    p.add_argument("--recipe", metavar="YAML", help="the pipeline config every seed runs (default: the installed "
                                                   "skillswitch/configs/pipeline.yaml)")
    p.add_argument("--resume", action="store_true", help="continue the study in --out")
    p.add_argument("--executor", choices=STUDY_EXECUTORS, default="serial",
                   help="where the seeds run: serial (one after another in this process, the default) or ray (one "
                        "Ray task each)")
    p.add_argument("--ray-address", metavar="ADDR", help="with --executor ray: a running cluster's address "
                                                         "(default: start a local Ray)")
    p.add_argument("--stop-after", metavar="STAGE", help="stop each seed once this stage is done (as pipeline's "
                                                         "--stop-after); --resume goes on from there")
    quiet_option(p)
    p.set_defaults(func=_cmd_study)
    add_summary(subcommands(p, "study_command", "SUBCOMMAND", required=False))


def add_summary(kinds) -> None:
    from skillswitch.evaluate.study_summary import STUDY_EVAL_SEED, SummarySettings

    s = SummarySettings()
    p = add_command(
        kinds, "summary", "evaluate every finished seed of a study and aggregate over the seeds",
        "Every seed of DIR whose stages are all done, evaluated on seeds no training used: each expert "
        f"({s.expert_episodes} episodes: falls, contact match, speed, recovery within 3 s), the composite and the "
        f"rule-switched baseline on the same goal episodes of 10 s ({s.goal_episodes} per batch: goals reached, all "
        "and within 45 deg ahead, falls, each band's steps led by its gait, falls within 2 s after a gait change), "
        "the discovered (x1, x2) against (2, 5) on the same further episodes (paired standard errors, positive: "
        f"better), the estimator's forward-velocity RMSE ({s.estimator_episodes} episodes a gait) and each stage's "
        "wall-clock.  The counts make a rate's 95% Wilson interval at its bar at most +-0.05 (docs/design.md).  "
        "Each seed's evaluation is cached in DIR/seed-S/summary-eval.json.",
        "Per metric: per_seed, mean, iqm, ci95 (the mean's 95% stratified-bootstrap interval, rliable's, 2,000 "
        "resamples; [v, v] with one seed) and iqm_ci95; per bar of issue 38 its pass or fail per seed.  Writes "
        "DIR/study-summary.json and the figure DIR/study.png.  Needs rliable: pip install 'skillswitch[study]'.")
    p.add_argument("dir", metavar="DIR", help="the study's directory (holding study.json)")
    p.add_argument("--episodes", type=integer(1), metavar="N", help="every evaluation's episodes (default: the "
                                                                    "counts above)")
    p.add_argument("--eval-seed", type=integer(0), metavar="S",
                   help=f"the evaluation seed (and S + 1, S + 2; default: {STUDY_EVAL_SEED}, which no training and "
                        "no other evaluation uses)")
    json_option(p)
    quiet_option(p)
    p.set_defaults(func=_cmd_summary)


def _cmd_study(args: argparse.Namespace) -> int:
    from skillswitch.study import parse_seeds, run_study

    missing = [flag for flag, value in (("--seeds", args.seeds), ("--out", args.out)) if value is None]
    if missing:
        raise SkillswitchError(f"study needs {' and '.join(missing)} (or: study summary DIR)")
    record = run_study(args.out, parse_seeds(args.seeds), args.recipe, resume=args.resume, executor=args.executor,
                       ray_address=args.ray_address or "", stop_after=args.stop_after, progress_bar=not args.quiet)
    return print_result(record, True)


def _cmd_summary(args: argparse.Namespace) -> int:
    from skillswitch.evaluate.study_summary import format_summary, study_summary, summary_settings

    summary = study_summary(args.dir, summary_settings(args.episodes, args.eval_seed), progress_bar=not args.quiet)
    if args.json:
        return print_result(summary, True)
    print(format_summary(summary))
    return 0
