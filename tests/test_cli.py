"""The command line: help texts, JSON outputs, one-line errors."""
import json
import subprocess
import sys

from skillswitch.bench.env import bench_env
from skillswitch.cli import main


def run(*args):
    return subprocess.run([sys.executable, "-m", "skillswitch.cli", *args], capture_output=True, text=True)


def test_help_lists_commands():
    out = run("--help")
    assert out.returncode == 0 and "info" in out.stdout and "bench" in out.stdout


def test_bench_env_reports_both_rates_from_one_run():
    result = bench_env("trot", seconds=0.2, repeats=1)
    assert result["env_steps_per_s"] > 0 and result["raw_steps_per_s"] > 0
    assert abs(result["ratio"] - result["env_steps_per_s"] / result["raw_steps_per_s"]) < 0.01


def test_bench_env_cli_json(capsys):
    assert main(["bench", "env", "--seconds", "0.1", "--repeats", "1", "--json"]) == 0
    assert set(json.loads(capsys.readouterr().out)) >= {"env_steps_per_s", "raw_steps_per_s", "ratio"}


def test_unknown_task_is_one_error_line():
    out = run("bench", "env", "--task", "walk", "--seconds", "0.1")
    assert out.returncode == 2
    assert out.stderr.strip() == "skillswitch: error: unknown task 'walk'; valid tasks: recovery, trot, pace, bound, gallop, goal"
