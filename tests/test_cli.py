"""The command line: help texts, JSON outputs, one-line errors."""
import json
import subprocess
import sys

import pytest

from skillswitch.bench.env import bench_env
from skillswitch.cli import main


def run(*args):
    return subprocess.run([sys.executable, "-m", "skillswitch.cli", *args], capture_output=True, text=True)


def test_help_lists_commands():
    out = run("--help")
    assert out.returncode == 0 and "info" in out.stdout and "bench" in out.stdout


def test_bench_env_reports_both_rates_at_batch_1_and_8_from_one_run():
    result = bench_env("trot", seconds=0.2, repeats=1)
    for batch in ("batch_1", "batch_8"):
        rates = result[batch]
        assert rates["env_steps_per_s"] > 0 and rates["raw_steps_per_s"] > 0
        assert abs(rates["ratio"] - rates["env_steps_per_s"] / rates["raw_steps_per_s"]) < 0.01
    assert result["sim_threads"] >= 1


def test_bench_env_cli_json(capsys):
    assert main(["bench", "env", "--task", "goal", "--seconds", "0.1", "--repeats", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["task"] == "goal" and set(result["batch_8"]) == {"env_steps_per_s", "raw_steps_per_s", "ratio"}


def test_bench_learner_ratio_is_ours_against_sb3():
    from skillswitch.bench.learner import bench_learner

    result = bench_learner(seconds=0.05, repeats=3, updates_per_call=5)   # a chunk is the least a round times
    rounds = result["ratio_per_round"]
    assert len(rounds) == 3 and result["ratio"] == sorted(rounds)[1] > 0   # the median round's
    assert result["sb3"]["updates_per_s"] <= max(v for k, v in result["sb3"].items() if k.endswith("_threads"))
    # the roofline: XLA's count of one update (256x256 actor and twin critics at batch 128: ~0.3 GFLOP by
    # hand, 6 x batch x fan-in x fan-out per trained layer), achieved against the same run's matmul peak
    ours, roofline = result["ours"], result["roofline"]
    assert 0.25 < ours["gflop_per_update"] < 0.35
    assert roofline["matmul_shape"] == [128, 256, 256] and roofline["fp32_matmul_gflops"] > 1
    assert roofline["bf16_matmul_gflops"] > 1 and 0 < roofline["fraction_of_peak"] < 2


def test_bench_composite_times_the_update_on_kept_expert_outputs_against_rerunning_the_experts():
    from skillswitch.bench.learner import bench_composite

    result = bench_composite(seconds=0.05, repeats=3, updates_per_call=2)
    rounds = result["speedup_per_round"]
    assert len(rounds) == 3 and result["speedup"] == sorted(rounds)[1] > 0
    assert result["kept"]["updates_per_s"] > 0 and result["recomputed"]["updates_per_s"] > 0
    # the shipped experts (5 x 256x256) at batch 128 on the obs and the next obs: ~0.2 of ~0.53 GFLOP
    kept, recomputed = result["kept"]["gflop_per_update"], result["recomputed"]["gflop_per_update"]
    assert 0.45 < recomputed < 0.6 and 0.15 < recomputed - kept < 0.25


def test_unknown_task_is_one_error_line():
    out = run("bench", "env", "--task", "walk", "--seconds", "0.1")
    assert out.returncode == 2
    assert out.stderr.strip() == "skillswitch: error: unknown task 'walk'; valid tasks: recovery, trot, pace, bound, gallop, goal"


def every_command():
    from skillswitch.cli import build_parser
    from skillswitch.cli.docs import commands

    return list(commands(build_parser()))


def test_every_command_has_help_and_every_option_a_help_text(capsys):
    from skillswitch.cli import main
    from skillswitch.cli.docs import arguments

    for parser, help_text in every_command()[1:]:
        assert help_text, parser.prog
        assert all(a.help for a in arguments(parser)), parser.prog
        with pytest.raises(SystemExit) as exit_:
            main([*parser.prog.split()[1:], "--help"])
        assert exit_.value.code == 0 and capsys.readouterr().out.startswith(f"usage: {parser.prog}")


def test_docs_cli_md_is_the_parser_s_reference():
    from pathlib import Path

    from skillswitch.cli.docs import cli_reference

    docs = Path(__file__).resolve().parents[1] / "docs" / "cli.md"
    assert docs.read_text() == cli_reference(), "docs/cli.md is out of date: python -m skillswitch.cli.docs > docs/cli.md"
