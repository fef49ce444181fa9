"""`skillswitch pipeline`: every policy from scratch, in one resumable run.

Stages, in order (`PipelineConfig` names each one's recipe):
  expert/<skill>   `train` the five experts (a staged recipe's first stage inside
                   its run, as `train` does), each shipped to DIR/policies/<skill>
                   (`ship SKILL`);
  multiskill       `train-multiskill` on DIR/policies (CMA-ES included), shipped
                   to DIR/policies/multiskill (`ship multiskill`) with its landscape;
  estimator        `train-estimator` on DIR/policies (its sources: the five
                   experts and the composite), shipped to DIR/policies/estimator
                   (`ship estimator`);
  report           `report` on DIR/policies into DIR/report.

Every stage ships with `skillswitch.ship.ship_policy`, and `ship pipeline`
(`skillswitch.ship.ship_pipeline_run`) copies a finished run into policies/.

Each stage owns a record, DIR/stages/<name>.json (`skillswitch.pipeline_stages`:
status, fingerprint, env steps, updates, wall-clock), which the process running
it rewrites after every epoch, so the records survive kill -9; DIR/pipeline.json
gathers them, with each stage's seed.  A run given a seed (`--seed S`) trains
every stage with its own seed derived from S and the stage's name
(`pipeline_stages.stage_seed`; the composite's CMA-ES seed too); without one,
each stage takes its recipe's seed.  A
stage's fingerprint (`config_sha256`) hashes its recipe, resolved (`extends`
and a staged recipe's first stage read in), with the fingerprints of the stages
it is built on (and, in a run given a seed, its seeds): `--resume` skips a finished stage whose fingerprint is
unchanged, continues an unfinished one from its checkpoints, and retrains a
changed one with everything downstream of it (the old outputs are moved to
DIR/superseded/, never deleted).  The experts are independent: with
`--executor process` or `ray` they run as parallel workers (Ray tasks on the
cluster given; the run directory must be on a file system the workers share).
"""
from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
import os
import shutil
import statistics
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from skillswitch import jsonio
from skillswitch.bench.calibration import REFERENCE_POLICY_STEPS_PER_S, machine_calibration, scaled_to_reference
from skillswitch.config import RECIPES, boolean, build, field, integer, load_yaml, non_negative, positive, to_dict
from skillswitch.errors import SkillswitchError
from skillswitch.learn.executors import EXECUTORS, executor_options, make_executor
from skillswitch.npzio import write_text_atomic
from skillswitch.pipeline_stages import (CMA_SEED_NAME, Stage, StageRecord, last_metrics, read_stage_record, recipe_chain,
                                         resolved_recipe, run_stage, stage_record_path, stage_seed)
from skillswitch.tasks.goal import EXPERTS

RECORD = "pipeline.json"


def _is_expert_recipes(x) -> bool:
    return isinstance(x, dict) and set(x) == set(EXPERTS) and all(isinstance(v, str) and v for v in x.values())


def _is_optional_path(x) -> bool:
    return x is None or (isinstance(x, str) and bool(x))


@dataclass(frozen=True)
class PipelineConfig:
    # recipes: paths relative to the pipeline config's folder
    experts: dict = field({name: f"{name}.yaml" for name in EXPERTS},
                          "each expert's run config (`train SKILL --config`), by skill: " + ", ".join(EXPERTS),
                          _is_expert_recipes, "a path for each of " + ", ".join(EXPERTS))
    composite: str = field("multiskill.yaml", "the composite's run config (`train-multiskill --config`)",
                           lambda x: isinstance(x, str) and bool(x), "a path")
    estimator: str | None = field(None, "the estimator's run config (`train-estimator --config`); null: its defaults",
                                  _is_optional_path, "a path or null")
    estimator_pairs: int | None = field(None, "pairs the estimator collects (null: its config's)",
                                        lambda x: x is None or integer(1)(x), "an integer >= 1 or null")
    report_episodes: int = field(20, "evaluation episodes of each shipped policy's eval.json", integer(1),
                                 "integer >= 1")
    video_seconds: float = field(8.0, "length of each expert's video (and footfalls.png), s; 0: neither",
                                 non_negative, ">= 0")
    showcase_seconds: float = field(20.0, "length of the composite's showcase run and video, s; 0: no showcase",
                                    non_negative, ">= 0")
    landscape_episodes: int = field(50, "episodes of each cell of the composite's shipped landscape (sweep.json, "
                                    "landscape.png: its start, its switch distances and a 5x5 grid); 0: none",
                                    integer(0), "integer >= 0")
    landscape_seed: int = field(2027, "seed of the landscape's episodes", integer(0), "integer >= 0")
    report_page: bool = field(True, "end with `report` (DIR/report/index.html)", boolean, "true/false")
    report_quick: bool = field(False, "a report page that only checks it is whole (seconds, not minutes)", boolean,
                               "true/false")
    workers: int = field(2, "parallel expert workers with --executor process or a local Ray", integer(1),
                         "integer >= 1")
    calibration_seconds: float = field(1.0, "time of each of the machine calibration's two measurements, s (at a "
                                       "session's start and end; skillswitch.bench.calibration)", positive, "> 0")


def pipeline_config(path: str | os.PathLike | None) -> tuple[PipelineConfig, Path]:
    """The config at `path` (None: the installed recipes' pipeline.yaml) and the folder its paths are relative to."""
    if path is None:
        path = RECIPES / "pipeline.yaml"
    return build(PipelineConfig, load_yaml(path)), Path(path).parent


# ---------------------------------------------------------------- stages
def plan(config: PipelineConfig, base: Path, seed: int | None = None) -> list[Stage]:
    """The stages in the order they run, each with its seeds: derived from `seed` (`stage_seed`) or,
    with None, its recipe's."""
    experts = tuple(f"expert/{name}" for name in EXPERTS)
    stages = [Stage(f"expert/{name}", "expert", str(base / config.experts[name]), (), name) for name in EXPERTS]
    stages.append(Stage("multiskill", "multiskill", str(base / config.composite), experts))
    stages.append(Stage("estimator", "estimator", None if config.estimator is None else str(base / config.estimator),
                        (*experts, "multiskill")))
    if config.report_page:
        stages.append(Stage("report", "report", None, (*experts, "multiskill", "estimator")))
    return [dataclasses.replace(s, **(_recipe_seeds(s) if seed is None else _derived_seeds(s, seed))) for s in stages]


def _derived_seeds(stage: Stage, seed: int) -> dict:
    """A stage's seeds in a run given `--seed seed` (a staged expert's first stage takes the expert's)."""
    if stage.kind == "report":
        return {}
    return {"seed": stage_seed(seed, stage.name),
            "cma_seed": stage_seed(seed, CMA_SEED_NAME) if stage.kind == "multiskill" else None}


def _recipe_seeds(stage: Stage) -> dict:
    """The seeds a stage's recipe sets, its config's defaults where it sets none."""
    from skillswitch.learn.estimator import EstimatorConfig
    from skillswitch.learn.switch_config import SwitchSearchConfig
    from skillswitch.learn.train import TrainConfig

    if stage.kind == "report":
        return {}
    recipe = resolved_recipe(stage.recipe)
    default = EstimatorConfig().seed if stage.kind == "estimator" else TrainConfig().seed
    return {"seed": (recipe.get("train") or {}).get("seed", default),
            "cma_seed": (recipe.get("switch") or {}).get("seed", SwitchSearchConfig().seed)
            if stage.kind == "multiskill" else None}


def _sha256(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


def stages_up_to(stages: list[Stage], stop_after: str | None) -> list[Stage]:
    """The stages a run with `--stop-after stop_after` runs: up to and including that stage (a stage's
    name, or "experts"), all with None."""
    names = [s.name for s in stages]
    if stop_after == "experts":
        stop_after = names[len(EXPERTS) - 1]
    if stop_after is not None and stop_after not in names:
        raise SkillswitchError(f"unknown stage {stop_after!r}; valid: experts, {', '.join(names)}")
    return stages if stop_after is None else stages[:names.index(stop_after) + 1]


def fingerprints(stages: list[Stage], config: PipelineConfig, seed: int | None = None) -> dict[str, str]:
    """Each stage's config_sha256: its kind, its resolved recipe, the settings it reads from the
    pipeline config, the fingerprints of the stages it is built on and, in a run given `seed`, its
    seeds (without one they are the recipe's, already hashed: a run without --seed keeps the
    fingerprints it had before seeds could be given)."""
    settings = {"expert": ("report_episodes", "video_seconds"),
                "multiskill": ("report_episodes", "showcase_seconds", "landscape_episodes", "landscape_seed"),
                "estimator": ("estimator_pairs", "report_episodes"), "report": ("report_quick",)}
    out: dict[str, str] = {}
    for s in stages:
        hashed = {"kind": s.kind, "skill": s.skill, "recipe": resolved_recipe(s.recipe),
                  "settings": {k: getattr(config, k) for k in settings[s.kind]}, "after": [out[a] for a in s.after]}
        if seed is not None:
            hashed["seeds"] = {"seed": s.seed, "cma_seed": s.cma_seed}
        out[s.name] = _sha256(hashed)
    return out


def recipe_sha256(config_path: str | os.PathLike | None) -> str:
    """The hash of a pipeline config and every recipe it names, resolved: a run's config_sha256 without
    --seed.  A seed study compares it: the study is of one recipe, its runs differ in their seed only."""
    config, base = pipeline_config(config_path)
    return _sha256({"config": to_dict(config), "stages": fingerprints(plan(config, base), config)})


# ---------------------------------------------------------------- the whole run
def _commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True,
                             cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() or None
    except (OSError, subprocess.CalledProcessError):
        return None


def _stage_outputs(root: Path, stage: Stage) -> list[Path]:
    if stage.kind == "expert":
        return [root / "experts" / stage.skill, root / "policies" / stage.skill]
    if stage.kind == "report":
        return [root / "report"]
    return [root / stage.kind, root / "policies" / stage.kind]


def read_record(root: Path) -> dict:
    """DIR/pipeline.json of the run in `root`; a missing, corrupt or cut-short one is a one-line error."""
    path = Path(root) / RECORD
    if not path.is_file():
        raise SkillswitchError(f"{path} does not exist: {root} holds no pipeline run")
    try:
        data = json.loads(path.read_text())
        assert isinstance(data, dict) and isinstance(data["stages"], list)
        assert all(isinstance(row, dict) and {"name", "status"} <= set(row) for row in data["stages"])
        float(data["total_wall_clock_s"])
        return data
    except (ValueError, KeyError, TypeError, AssertionError):
        raise SkillswitchError(f"{path} is not a pipeline record (corrupt or cut short)") from None


class Pipeline:
    """The run in DIR: its plan, fingerprints and record (`pipeline.json`)."""

    def __init__(self, out: str | os.PathLike, config_path: str | os.PathLike | None = None, resume: bool = False,
                 executor: str | None = None, ray_address: str = "", progress_bar: bool = True,
                 seed: int | None = None):
        if executor is not None and executor not in EXECUTORS:
            raise SkillswitchError(f"unknown executor {executor!r}; valid executors: {', '.join(EXECUTORS)}")
        if seed is not None and not (isinstance(seed, int) and seed >= 0):
            raise SkillswitchError(f"the pipeline's seed must be an integer >= 0, got {seed!r}")
        self.root = Path(out)
        self.config, base = pipeline_config(config_path)
        self.executor, self.ray_address, self.progress_bar = executor, ray_address, progress_bar
        record = self.root / RECORD
        if record.exists() and not resume:
            raise SkillswitchError(f"{self.root} already holds a pipeline run; pass --resume to continue it "
                                   "or choose another --out")
        if resume and not record.is_file():
            raise SkillswitchError(f"nothing to resume: {record} does not exist")
        self.saved = read_record(self.root) if resume else None
        if self.saved is not None:   # a run has one seed: a resumed run keeps the one it started with
            started_with = self.saved.get("seed")
            if seed is not None and seed != started_with:
                raise SkillswitchError(f"{self.root} was started with " + ("no --seed" if started_with is None else
                                       f"--seed {started_with}") + f", not --seed {seed}: a run has one seed; "
                                       "resume it without --seed, or start another --out")
            seed = started_with
        self.seed = seed
        self.stages = plan(self.config, base, seed)
        self.shas = fingerprints(self.stages, self.config, seed)
        self.config_sha = _sha256({"config": to_dict(self.config), "stages": self.shas})
        self.commit = _commit()
        self._session_start = time.monotonic()
        self._wall_before = float(self.saved["total_wall_clock_s"]) if self.saved else 0.0
        self.started = self.saved["started"] if self.saved else \
            datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
        self.calibration = list(self.saved.get("calibration", [])) if self.saved else []
        self._session_calibration = len(self.calibration)   # where this session's own measurements begin

    def calibrate(self, when: str) -> None:
        """The machine's rates now (`when`: this session's start or end); a resumed run keeps every session's."""
        self.calibration.append({"when": when, **machine_calibration(self.config.calibration_seconds)})

    # ------------------------------------------------------------ changed recipes
    def retire_changed(self) -> list[str]:
        """Stages whose fingerprint changed since their record: their outputs go to DIR/superseded/.
        Returns their names; announces each on one line."""
        changed = []
        for stage in self.stages:
            path = stage_record_path(self.root, stage)
            saved = read_stage_record(path)
            if saved is None or saved.get("config_sha256") == self.shas[stage.name]:
                continue
            changed.append(stage.name)
            old = str(saved.get("config_sha256", ""))[:8]
            moved = self.root / "superseded" / f"{stage.name.replace('/', '-')}-{old}"
            moved.mkdir(parents=True, exist_ok=True)
            for p in [*_stage_outputs(self.root, stage), path]:
                if p.exists():
                    shutil.move(str(p), str(moved / p.name))
        if changed:
            direct = [n for n in changed if not set(next(s for s in self.stages if s.name == n).after) & set(changed)]
            print(f"pipeline: recipe changed for {', '.join(direct)}: retraining {', '.join(changed)} "
                  f"(earlier outputs in {self.root / 'superseded'})", flush=True)
        return changed

    # ------------------------------------------------------------ the record
    def write_record(self) -> dict:
        stages = []
        for stage in self.stages:
            data = StageRecord(self.root, stage, self.shas[stage.name]).data
            row = {k: data[k] for k in ("name", "status", "config_sha256", "init_from", "env_steps", "updates",
                                         "wall_clock_s")}
            row["seed"] = stage.seed
            if stage.kind == "multiskill":
                row["cma_seed"] = stage.cma_seed
            if data["init_from"] is not None:   # a staged recipe: each earlier stage is a row of its own
                stages.extend(self._earlier_stage_rows(stage, row))
            stages.append(row)
        record = {"run": self.root.name, "commit": self.commit, "config_sha256": self.config_sha, "seed": self.seed,
                  "started": self.started, "stages": stages,
                  "total_wall_clock_s": self._wall_before + time.monotonic() - self._session_start}
        if self.calibration[self._session_calibration:]:
            self._add_reference_times(record)
        self.root.mkdir(parents=True, exist_ok=True)
        write_text_atomic(self.root / RECORD, jsonio.dumps(record, indent=1) + "\n")
        return record

    def _add_reference_times(self, record: dict) -> None:
        """Every time in `record` also as the reference machine's (`bench.calibration`): what this session
        ran, scaled by this session's measured speed; a stage an earlier session finished keeps the time
        that session gave it."""
        rate = statistics.mean(c["mj_step_policy_steps_per_s"] for c in self.calibration[self._session_calibration:])
        earlier = {row["name"]: row for row in (self.saved or {}).get("stages", [])}
        for row in record["stages"]:
            old = earlier.get(row["name"], {})
            same = old.get("wall_clock_s") == row["wall_clock_s"] and "reference_wall_clock_s" in old
            row["reference_wall_clock_s"] = old["reference_wall_clock_s"] if same else \
                round(scaled_to_reference(row["wall_clock_s"], rate), 1)
        before = (self.saved or {}).get("total_reference_wall_clock_s", scaled_to_reference(self._wall_before, rate))
        record.update(calibration=self.calibration, reference_policy_steps_per_s=REFERENCE_POLICY_STEPS_PER_S,
                      total_reference_wall_clock_s=round(before + scaled_to_reference(
                          record["total_wall_clock_s"] - self._wall_before, rate), 1))

    def _earlier_stage_rows(self, stage: Stage, row: dict) -> list[dict]:
        """The earlier stages of a staged expert recipe, first first, taken out of `row`: stage k of n
        trained in the expert's init-run/ nested n - k deep, with the expert's seed, and is named
        `<stage>/stage<k>` (the final stage keeps the stage's own name)."""
        from skillswitch.learn.train import INIT_RUN

        recipes = recipe_chain(stage.recipe)[:-1]
        folders = [self.root / "experts" / stage.skill / Path(*[INIT_RUN] * depth)
                   for depth in range(len(recipes), 0, -1)]
        rows = []
        for k, (recipe, folder) in enumerate(zip(recipes, folders), start=1):
            m = last_metrics(folder)
            steps, updates, wall = int(m.get("env_steps", 0)), int(m.get("train/updates", 0)), float(m.get("wall_s", 0.0))
            next_started = bool(last_metrics(folder.parent))
            rows.append({"name": f"{stage.name}/stage{k}", "status": "done" if next_started else row["status"],
                         "config_sha256": _sha256(recipe if self.seed is None else {"recipe": recipe, "seed": stage.seed}),
                         "init_from": rows[-1]["name"] if rows else None, "env_steps": steps, "updates": updates,
                         "wall_clock_s": wall if next_started else row["wall_clock_s"], "seed": stage.seed})
            row.update(env_steps=row["env_steps"] - steps, updates=row["updates"] - updates,
                       wall_clock_s=max(0.0, row["wall_clock_s"] - wall) if next_started else 0.0)
        return rows

    def total_steps(self) -> int:
        """Env steps of every training stage's recipe (the run's progress bar counts these)."""
        from skillswitch.learn.train import TrainConfig

        return sum(int((part.get("train") or {}).get("steps", TrainConfig().steps))
                   for stage in self.stages if stage.kind in ("expert", "multiskill")
                   for part in recipe_chain(stage.recipe))

    # ------------------------------------------------------------ run
    def run(self, stop_after: str | None = None) -> dict:
        """Every stage (or those up to and including `stop_after`: a stage's name, or "experts") to its end."""
        from tqdm import tqdm

        wanted = stages_up_to(self.stages, stop_after)
        self.retire_changed()
        self.calibrate("start")
        self.write_record()
        bar = tqdm(total=self.total_steps(), unit="step", desc="pipeline", position=0, dynamic_ncols=True,
                   disable=not self.progress_bar)
        done_steps: dict[str, int] = {}

        def on_epoch(name: str, env_steps: int) -> None:
            done_steps[name] = env_steps
            bar.n = sum(done_steps.values())
            bar.refresh()
            self.write_record()

        for stage in self.stages:   # finished stages count as done
            data = StageRecord(self.root, stage, self.shas[stage.name]).data
            done_steps[stage.name] = int(data["env_steps"])
            if self.progress_bar:
                bar.write(f"{stage.name:>16}: {data['status']:<8} {data['env_steps']:>9,} env steps "
                          f"{data['wall_clock_s'] / 60:6.1f} min")
        on_epoch(self.stages[0].name, done_steps[self.stages[0].name])
        args = (str(self.root), self.config, self.executor, self.ray_address)
        experts = [s for s in wanted if s.kind == "expert"]
        try:
            if self.executor in (None, "serial"):
                for stage in experts:
                    run_stage(stage, self.shas[stage.name], *args, position=1, progress_bar=self.progress_bar,
                              on_epoch=on_epoch)
            else:
                options = executor_options(self.executor, self.config.workers, self.ray_address)
                with make_executor(self.executor, **options) as pool:
                    pool.map(run_stage, [(s, self.shas[s.name], *args, i + 1, self.progress_bar)
                                         for i, s in enumerate(experts)])
                for stage in experts:
                    on_epoch(stage.name, int(StageRecord(self.root, stage, self.shas[stage.name]).data["env_steps"]))
            for stage in wanted[len(experts):]:
                run_stage(stage, self.shas[stage.name], *args, position=1, progress_bar=self.progress_bar,
                          on_epoch=on_epoch)
        finally:
            bar.close()
        self.calibrate("end")
        return self.write_record()


def run_pipeline(out: str | os.PathLike, config_path: str | os.PathLike | None = None, resume: bool = False,
                 executor: str | None = None, ray_address: str = "", progress_bar: bool = True,
                 stop_after: str | None = None, seed: int | None = None) -> dict:
    """Every stage (up to `stop_after`) to its end, its seeds derived from `seed` (None: the recipes'
    seeds, or a resumed run's own); returns the record (`pipeline.json`)."""
    return Pipeline(out, config_path, resume, executor, ray_address, progress_bar, seed).run(stop_after)


__all__ = ["Pipeline", "PipelineConfig", "Stage", "fingerprints", "pipeline_config", "plan", "read_record",
           "recipe_sha256", "run_pipeline", "run_stage", "stage_seed", "stages_up_to"]
