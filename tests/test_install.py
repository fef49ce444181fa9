"""The package as a user installs it: a wheel in a fresh virtual environment, run from a directory
that is not the checkout, with the recipes that installed with it."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
RECIPE_NAMES = ("recovery", "trot", "trot-stage1", "trot-command", "pace", "bound", "bound-stage1", "gallop", "gallop-stage1",
                "multiskill", "multiskill-command", "pipeline")


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(the fresh environment's `skillswitch` script, a directory outside the checkout, the wheel).

    The wheel is built from a copy of the sources (so the checkout gets no build/ or egg-info) and
    installed without its dependencies into a new venv that sees this environment's packages
    through a .pth line: the package itself, its recipes and its entry point come from the wheel."""
    root = tmp_path_factory.mktemp("install")
    source = root / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, source / name)
    shutil.copytree(ROOT / "skillswitch", source / "skillswitch", ignore=shutil.ignore_patterns("__pycache__"))
    wheels = root / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
                    "-w", str(wheels), str(source)], check=True, capture_output=True)
    wheel, = wheels.glob("skillswitch-*.whl")
    venv = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    site, = (venv / "lib").glob("python3*/site-packages")
    ours = [p for p in sys.path if p.endswith("site-packages") and Path(p).is_dir()]
    (site / "dependencies.pth").write_text("\n".join(ours) + "\n")
    subprocess.run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install", "--quiet",
                    "--no-deps", str(wheel)], check=True, capture_output=True)
    elsewhere = root / "elsewhere"
    elsewhere.mkdir()
    return venv / "bin" / "skillswitch", elsewhere, wheel


def _environment(cwd: Path) -> dict[str, str]:
    """This environment, without the checkout on the path; the installed copy's numba kernels cached
    beside `cwd`, so that they compile once for every command of the module, not once in each."""
    return {**os.environ, "PYTHONPATH": "", "NUMBA_CACHE_DIR": str(cwd.parent / "numba")}


def _run(script: Path, cwd: Path, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([str(script), *args], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env=_environment(cwd))


def test_the_wheel_holds_every_recipe(installed):
    _, _, wheel = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    assert {f"skillswitch/configs/{name}.yaml" for name in RECIPE_NAMES} <= names
    assert "skillswitch/robot/a1.xml" in names


def test_an_installed_recipe_trains_from_any_directory(installed):
    script, elsewhere, _ = installed
    found = _run(script, elsewhere, "recipes", "trot")
    assert found.returncode == 0, found.stderr
    trot = Path(found.stdout.strip())
    assert trot.is_file() and ROOT not in trot.parents, trot   # the wheel's copy, not the checkout's
    # a staged recipe: its first stage (train.init_from, relative to the recipe) is found and trained first
    done = _run(script, elsewhere, "train", "trot", "--config", str(trot), "--steps", "200", "--out", "trot",
                "--quiet")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    saved = yaml.safe_load((elsewhere / "trot" / "config.yaml").read_text())
    assert saved["task"]["weights"]["yaw_rate"] == yaml.safe_load(trot.read_text())["task"]["weights"]["yaw_rate"]
    assert Path(saved["train"]["init_from"]) == trot.parent / "trot-stage1.yaml"
    assert (elsewhere / "trot" / "init-run" / "policy.npz").is_file() and summary["task/target_speed"] == 0.8


def test_the_pipeline_starts_from_any_directory_on_the_installed_recipes(installed):
    """`pipeline --out DIR --stop-after expert/recovery` with no config: the installed recipes.  The
    stage trains for minutes, so the test waits for its first epoch, then stops it."""
    script, elsewhere, _ = installed
    out = elsewhere / "pipeline"
    process = subprocess.Popen([str(script), "pipeline", "--out", str(out), "--stop-after", "expert/recovery",
                                "--quiet"], cwd=elsewhere, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               env=_environment(elsewhere), start_new_session=True)
    metrics = out / "experts" / "recovery" / "metrics.jsonl"
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and process.poll() is None:
            if metrics.is_file() and metrics.read_text().strip():
                break
            time.sleep(1)
        assert process.poll() is None, process.communicate()[1].decode()[-2000:]
        first_epoch = json.loads(metrics.read_text().splitlines()[0])
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    assert first_epoch["env_steps"] >= 5000   # the installed recovery recipe's first epoch
    saved = yaml.safe_load((out / "experts" / "recovery" / "config.yaml").read_text())
    installed_recipe = yaml.safe_load(Path(_run(script, elsewhere, "recipes", "recovery").stdout.strip()).read_text())
    assert saved["train"]["steps"] == installed_recipe["train"]["steps"] == 200000
