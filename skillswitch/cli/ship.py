"""`skillswitch ship KIND | pipeline` and `skillswitch report`: ship a policy, build the evaluation page."""
from __future__ import annotations

import argparse
from pathlib import Path

from skillswitch.cli.common import add_command, integer, number, print_result, quiet_option, subcommands

SHIPPED = "Copies the trained policy and its config from --run into --out, checked by loading it first, and adds " \
          "eval.json (what `skillswitch eval` prints, on the shipped copy), figures and a video."
REPLACE = "a folder that already holds another policy is only replaced with --force"


def add_commands(sub) -> None:
    add_ship(sub)
    add_report(sub)


# ---------------------------------------------------------------- ship
def add_ship(sub) -> None:
    from skillswitch.tasks.config import TASK_NAMES

    ship = add_command(sub, "ship", "ship a trained policy (an expert, the composite, the estimator) into policies/, "
                                    "or a finished pipeline run's policies", SHIPPED,
                       "ship pipeline copies every policy a finished `skillswitch pipeline` run shipped into "
                       "policies/ at once.")
    kinds = subcommands(ship, "kind", "KIND")
    for skill in TASK_NAMES:
        p = add_command(kinds, skill, f"ship a {skill} expert trained by `skillswitch train {skill}`", SHIPPED,
                        "Writes policy.npz, policy.json, config.yaml, eval.json, robustness.json (the evaluation "
                        "under 50 N pushes, on friction 0.5 and, for a turning expert, turning each way), "
                        "learning_curve.png, footfalls.png and video.mp4.")
        _ship_options(p, skill, "run directory of `skillswitch train`")
        p.add_argument("--video-seconds", type=number(0.0, 60.0), default=8.0, metavar="S",
                       help="length of the episode footfalls.png and video.mp4 show (default: 8 s; 0: neither)")
    p = add_command(kinds, "multiskill", "ship a composite trained by `skillswitch train-multiskill`", SHIPPED,
                    "Writes gating.npz, multiskill.json (expert paths rewritten relative to --out, hashes kept), "
                    "config.yaml, cma_history.json and cma_es.png (if the run has a CMA-ES history), "
                    "learning_curve.png (if it has metrics.jsonl), eval.json, and from a showcase run (a goal jumping "
                    "away, one forced fall) showcase.png (speed, expert weights, distance bands, roll and pitch), "
                    "weight_bars.png, footfalls.png and video.mp4.")
    _ship_options(p, "multiskill", "the folder with gating.npz, multiskill.json and config.yaml (a "
                                   "`train-multiskill` run)")
    p.add_argument("--video-seconds", type=number(0.0, 60.0), default=20.0, metavar="S",
                   help="length of the showcase run its figures and video show (default: 20 s; 0: no showcase)")
    p = add_command(kinds, "estimator", "ship a velocity estimator trained by `skillswitch train-estimator`", SHIPPED,
                    "Writes estimator.npz, estimator.json, config.yaml, eval.json and estimate.png, both with the "
                    "default sensor noise (the readings a deployed estimator gets).")
    _ship_options(p, "estimator", "run directory of `skillswitch train-estimator`")
    p.add_argument("--experts", metavar="DIR", help="the folder of the five experts and multiskill/ whose episodes "
                                                   "evaluate it (default: --out's parent)")
    add_ship_pipeline(kinds)


def _ship_options(parser: argparse.ArgumentParser, kind: str, run: str) -> None:
    parser.add_argument("--run", required=True, help=run)
    parser.add_argument("--out", default=f"policies/{kind}", help=f"destination folder (default: policies/{kind}); "
                                                                  + REPLACE)
    parser.add_argument("--force", action="store_true", help="replace a different policy in --out, even one that a "
                                                             "composite beside it depends on")
    parser.add_argument("--episodes", type=integer(1), default=20, help="evaluation episodes for eval.json (default: 20)")
    parser.set_defaults(func=_cmd_ship_policy)


def _cmd_ship_policy(args: argparse.Namespace) -> int:
    from skillswitch.ship import ship_policy

    options = {"experts": args.experts} if args.kind == "estimator" else \
        {"showcase_s" if args.kind == "multiskill" else "video_s": args.video_seconds}
    return print_result(ship_policy(args.kind, args.run, args.out, episodes=args.episodes, force=args.force,
                                    **options), True)


def add_ship_pipeline(kinds) -> None:
    p = add_command(kinds, "pipeline", "copy a finished pipeline run's policies into policies/, each naming the run",
                    "Every folder of RUN/policies replaces its namesake in --out whole; each policy's metadata "
                    "(policy.json, multiskill.json, estimator.json) gets `pipeline`: the run, its commit, the stage "
                    "and the stage's fingerprint, and the composite's expert hashes follow its stamped experts.  The "
                    "run's record goes to OUT/pipeline.json.  Nothing is written unless every stage of the run is done.")
    p.add_argument("--run", required=True, help="a finished `skillswitch pipeline` run directory, e.g. runs/pipeline")
    p.add_argument("--out", default="policies", help="where the policies go (default: policies)")
    p.set_defaults(func=_cmd_ship_pipeline)


def _cmd_ship_pipeline(args: argparse.Namespace) -> int:
    from skillswitch.pipeline import RECORD
    from skillswitch.ship import ship_pipeline_run

    for name in ship_pipeline_run(args.run, args.out):
        print(f"shipped {Path(args.run) / 'policies' / name} -> {Path(args.out) / name}")
    print(f"wrote {Path(args.out) / RECORD} (the run's record)")
    return 0


# ---------------------------------------------------------------- report
def add_report(sub) -> None:
    rep = add_command(
        sub, "report", "the whole evaluation of the shipped policies as one HTML page",
        "The whole evaluation of --policies as one page, OUT/index.html (default report/index.html), with its "
        "figures and videos beside it and OUT/report.json: each expert's shipped eval.json and robustness.json "
        "beside a re-evaluation now; the composite against the rule-switched baseline on unseen episodes, "
        "transitions included; both showcases with videos; weight bars, CMA-ES curves. It takes minutes; --quick "
        "in seconds.")
    rep.add_argument("--policies", default="policies",
                     help="the folder of shipped policies, five experts and multiskill/ (default: policies)")
    rep.add_argument("--out", default="report", help="the page's folder (default: report)")
    rep.add_argument("--episodes", type=integer(1), help="episodes per batch for the composite and the baseline "
                                                         "(default: 30)")
    rep.add_argument("--seed", type=integer(0), help="the evaluation seed (default: 3000000, which no training run "
                                                     "and no shipped eval.json used)")
    rep.add_argument("--expert-episodes", type=integer(0), metavar="N",
                     help="episodes of each expert's re-evaluation beside its shipped numbers (default: 10; 0: "
                          "shipped numbers only)")
    rep.add_argument("--quick", action="store_true", help="2 episodes of 2 s, a 2 s showcase, 160x120 videos; checks "
                                                          "the page is whole in seconds (the page says so)")
    rep.add_argument("--study", metavar="DIR", help="add a seed study's statistics (DIR/study-summary.json, from "
                                                   "`study summary DIR`; default: --policies' own, if it holds one)")
    quiet_option(rep)
    rep.set_defaults(func=_cmd_report)


def _cmd_report(args: argparse.Namespace) -> int:
    import dataclasses

    from skillswitch.evaluate.report_page import QUICK, ReportSettings, build_report

    settings = QUICK if args.quick else ReportSettings()
    overrides = {k: v for k, v in (("episodes", args.episodes), ("seed", args.seed),
                                   ("expert_episodes", args.expert_episodes)) if v is not None}
    result = build_report(args.policies, args.out, dataclasses.replace(settings, **overrides),
                          progress_bar=not args.quiet, study=args.study)
    return print_result(result, True)
