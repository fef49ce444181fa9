"""One stage of `skillswitch pipeline`: what it is, its seeds, its record, and running it.

A stage's record, DIR/stages/<name>.json (status, fingerprint, env steps,
updates, wall-clock), is rewritten by the process running the stage after every
epoch, so it survives kill -9; `skillswitch.pipeline.Pipeline` gathers the
records into DIR/pipeline.json.  `run_stage` is module-level and takes plain
arguments, so that a worker process or a Ray task can run it.
"""
from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from skillswitch import jsonio
from skillswitch.config import load_yaml
from skillswitch.errors import SkillswitchError
from skillswitch.learn.executors import executor_options, make_executor
from skillswitch.npzio import write_text_atomic

if TYPE_CHECKING:
    from skillswitch.pipeline import PipelineConfig

STAGE_STATUSES = ("pending", "running", "done")
CMA_SEED_NAME = "multiskill/cma-es"   # the name the composite's CMA-ES seed is derived under


def stage_seed(seed: int, name: str) -> int:
    """The seed of stage `name` (or of CMA_SEED_NAME) in a run given `pipeline --seed seed`: the first
    32-bit word of numpy's SeedSequence of [seed, the name's UTF-8 bytes...], halved to 31 bits so that
    every consumer takes it.  The same on every machine; distinct names give unrelated seeds."""
    return int(np.random.SeedSequence([seed, *name.encode()]).generate_state(1, np.uint32)[0]) >> 1


@dataclass(frozen=True)
class Stage:
    name: str
    kind: str                      # expert, multiskill, estimator, report
    recipe: str | None             # its run config file (None: defaults)
    after: tuple[str, ...]         # the stages it is built on
    skill: str | None = None
    seed: int | None = None        # the training seed it runs with (None: it trains nothing)
    cma_seed: int | None = None    # the composite's CMA-ES seed (None for every other stage)


def stage_record_path(root: Path, stage: Stage) -> Path:
    return root / "stages" / f"{stage.name.replace('/', '-')}.json"


class StageRecord:
    """DIR/stages/<name>.json: what one stage has done, rewritten atomically by whoever runs it."""

    def __init__(self, root: Path, stage: Stage, sha: str):
        self.path = stage_record_path(root, stage)
        self.stage, self.sha = stage, sha
        saved = read_stage_record(self.path)
        self.data = saved if saved and saved.get("config_sha256") == sha else {
            "name": stage.name, "status": "pending", "config_sha256": sha, "init_from": None,
            "env_steps": 0, "updates": 0, "wall_clock_s": 0.0}
        self._session_start, self._wall_before = time.monotonic(), float(self.data["wall_clock_s"])

    def update(self, **values) -> None:
        self.data.update(values, wall_clock_s=self._wall_before + time.monotonic() - self._session_start,
                         pid=os.getpid())   # which process ran it last (a worker's, with an executor)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(self.path, jsonio.dumps(self.data, indent=1) + "\n")


def read_stage_record(path: Path) -> dict | None:
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except ValueError:
        raise SkillswitchError(f"{path} is not a stage record (corrupt JSON); move it away to rerun that stage") from None
    if not isinstance(data, dict) or data.get("status") not in STAGE_STATUSES:
        raise SkillswitchError(f"{path} is not a stage record; move it away to rerun that stage")
    return data


def last_metrics(run: Path) -> dict:
    """The last line of a run's metrics.jsonl ({} if none yet)."""
    path = run / "metrics.jsonl"
    if not path.is_file():
        return {}
    with open(path, "rb") as f:
        f.seek(max(0, f.seek(0, os.SEEK_END) - 65536))
        lines = f.read().decode(errors="replace").strip().splitlines()
    for line in reversed(lines):
        try:
            return json.loads(line)
        except ValueError:
            continue    # a line cut by kill -9
    return {}


def resolved_recipe(path: str | None) -> dict:
    """A run config file as its trainer reads it: `extends` merged, a staged recipe's first stage read in."""
    if path is None:
        return {}
    data = load_yaml(path)
    first = (data.get("train") or {}).get("init_from")
    if isinstance(first, str) and first.endswith((".yaml", ".yml")):
        data = {**data, "train": {**data["train"], "init_from": resolved_recipe(first)}}
    return data


def recipe_chain(path: str | None) -> list[dict]:
    """A staged recipe's stages as their trainer reads them, first first, each with its own
    `train.init_from` left as `resolved_recipe` gives it; a one-stage recipe is one."""
    chain = [resolved_recipe(path)]
    while isinstance((chain[0].get("train") or {}).get("init_from"), dict):
        chain.insert(0, chain[0]["train"]["init_from"])
    return chain


def _training_counts(run: Path) -> dict:
    """env_steps and updates of a run, those of its staged recipe's earlier stages included (each in the
    init-run/ of the stage after it)."""
    from skillswitch.learn.loop import INIT_RUN

    counts = {"env_steps": 0, "updates": 0}
    folder = run
    while folder.is_dir():
        m = last_metrics(folder)
        counts["env_steps"] += int(m.get("env_steps", 0))
        counts["updates"] += int(m.get("train/updates", 0))
        folder = folder / INIT_RUN
    return counts


def _drive(epochs, record: StageRecord, run: Path, on_epoch=None) -> dict:
    """Run a training generator to its end, recording after every epoch."""
    from skillswitch.learn.train import run_epochs

    def recorded(summary: dict) -> None:
        counts = _training_counts(run)
        record.update(**counts)
        if on_epoch is not None:
            on_epoch(record.stage.name, counts["env_steps"])

    return run_epochs(epochs, recorded)


def run_stage(stage: Stage, sha: str, root: str, config: PipelineConfig, executor: str | None, ray_address: str,
              position: int = 1, progress_bar: bool = True, on_epoch=None) -> dict:
    """Run (or continue) one stage to its end, with the stage's seeds; returns its record."""
    from skillswitch.ship import ship_policy

    root = Path(root)
    record = StageRecord(root, stage, sha)
    if record.data["status"] == "done":
        return record.data
    record.update(status="running")
    policies = root / "policies"
    if stage.kind == "expert":
        from skillswitch.learn.train import INIT_RUN, has_checkpoint, is_run_config, run_config, skill_epochs

        run = root / "experts" / stage.skill
        recipe = run_config(stage.skill, stage.recipe, seed=stage.seed)   # a staged recipe's first stage too
        staged = is_run_config(recipe.train.init_from)
        resume = has_checkpoint(run) or (staged and has_checkpoint(run / INIT_RUN))
        if staged:   # a chain of stages: the last before this one is stage<n>
            record.data["init_from"] = f"{stage.name}/stage{len(recipe_chain(stage.recipe)) - 1}"
        _drive(skill_epochs(recipe, run, resume=resume, progress_bar=progress_bar, position=position),
               record, run, on_epoch)
        ship_policy(stage.skill, run, policies / stage.skill, episodes=config.report_episodes, force=True,
                    video_s=config.video_seconds)
    elif stage.kind == "multiskill":
        from skillswitch.learn.multiskill import multiskill_epochs, multiskill_run_config
        from skillswitch.learn.train import has_checkpoint

        run = root / "multiskill"
        recipe = multiskill_run_config(str(policies), stage.recipe, seed=stage.seed, cma_seed=stage.cma_seed,
                                       executor=executor, ray_address=ray_address or None)
        _drive(multiskill_epochs(recipe, run, resume=has_checkpoint(run), progress_bar=progress_bar,
                                 position=position), record, run, on_epoch)
        ship_policy("multiskill", run, policies / "multiskill", episodes=config.report_episodes, force=True,
                    showcase_s=config.showcase_seconds)
        if config.landscape_episodes:
            from skillswitch.evaluate.sweep import ship_landscape

            kind = "process" if config.workers > 1 else "serial"
            with make_executor(kind, **executor_options(kind, config.workers)) as pool:
                ship_landscape(policies / "multiskill", config.landscape_episodes, config.landscape_seed, pool,
                               in_flight=config.workers, progress_bar=progress_bar)
    elif stage.kind == "estimator":
        from skillswitch.learn.estimator import estimator_run_config, train_estimator

        run = root / "estimator"
        recipe = estimator_run_config(str(policies), stage.recipe, pairs=config.estimator_pairs, seed=stage.seed)
        train_estimator(recipe, run, resume=(run / "config.yaml").is_file(), progress_bar=progress_bar)
        ship_policy("estimator", run, policies / "estimator", episodes=config.report_episodes, force=True,
                    experts=policies)
    else:
        from skillswitch.evaluate.report_page import QUICK, ReportSettings, build_report

        build_report(policies, root / "report", QUICK if config.report_quick else ReportSettings(),
                     progress_bar=progress_bar)
    record.update(status="done")
    return record.data
