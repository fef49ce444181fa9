"""`skillswitch study`: one `pipeline --seed S` per training seed, and a record of them all.

DIR/seed-S/ is seed S's pipeline run (its own pipeline.json, stages and
policies), DIR/study.json the study: its seeds, its recipe (the pipeline config,
and the hash of it and of every recipe it names, `pipeline.recipe_sha256`), each
seed's run and status, the executor and the start and end.  study.json is
rewritten atomically whenever a seed starts or ends.  A study is of one recipe
and one set of seeds: resuming it with others is refused, because mixing them
would make a study no recipe describes.  `--resume` skips a seed whose stages
are done and resumes an interrupted one exactly as `pipeline --resume` does.
With `--executor ray` each seed is one Ray task asking for the CPUs a pipeline
uses (its config's `workers`), so a cluster runs each seed on a node of its
own; DIR must then be on a file system the nodes share.
"""
from __future__ import annotations

import datetime
import json
import os
import time
from pathlib import Path

from skillswitch import jsonio
from skillswitch.errors import SkillswitchError
from skillswitch.npzio import write_text_atomic
from skillswitch.pipeline import RECORD, pipeline_config, plan, read_record, recipe_sha256, run_pipeline, stages_up_to

STUDY_RECORD = "study.json"
STUDY_EXECUTORS = ("serial", "ray")
# pending: no run yet; running: in progress now; interrupted: a run cut short (resume it); stopped: the stages up to
# --stop-after are done; done: every stage is; failed: the run raised (its error is in the row)
SEED_STATUSES = ("pending", "running", "interrupted", "stopped", "done", "failed")
FINISHED = ("stopped", "done")


def parse_seeds(text: str) -> list[int]:
    """--seeds "0,1,2" as a list: distinct integers >= 0, at least one."""
    parts = [p.strip() for p in text.split(",")]
    try:
        seeds = [int(p) for p in parts]
    except ValueError:
        raise SkillswitchError(f"--seeds {text!r}: expected integers >= 0 separated by commas, e.g. 0,1,2,3,4") \
            from None
    check_seeds(seeds)
    return seeds


def check_seeds(seeds: list[int]) -> None:
    if not seeds:
        raise SkillswitchError("a study needs at least one seed")
    bad = [s for s in seeds if not (isinstance(s, int) and s >= 0)]
    if bad:
        raise SkillswitchError(f"a study's seeds must be integers >= 0, got {bad[0]!r}")
    twice = sorted({s for s in seeds if seeds.count(s) > 1})
    if twice:
        raise SkillswitchError(f"seed {twice[0]} is given twice: each seed is one run")


def seed_run(root: Path, seed: int) -> Path:
    return root / f"seed-{seed}"


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def seed_row(root: Path, seed: int, wanted: list[str]) -> dict:
    """Seed `seed`'s row as its run's pipeline.json shows it: done (every stage done), stopped (the `wanted`
    stages done), interrupted (a record, stages to go) or pending (no record)."""
    run = seed_run(root, seed)
    row = {"seed": seed, "run": run.name, "status": "pending", "error": None, "wall_clock_s": 0.0}
    if not (run / RECORD).is_file():
        return row
    record = read_record(run)
    done = {s["name"] for s in record["stages"] if s["status"] == "done"}
    status = "done" if done >= {s["name"] for s in record["stages"]} else \
        "stopped" if done >= set(wanted) else "interrupted"
    return {**row, "status": status, "wall_clock_s": float(record["total_wall_clock_s"])}


def run_seed(root: str, config_path: str | None, seed: int, wanted: list[str], stop_after: str | None,
             progress_bar: bool) -> dict:
    """Run (or resume) seed `seed`'s pipeline into root/seed-S; returns its row.  Module-level with plain
    arguments, so that a Ray task can run it.  Whatever the run raises is the row's error: the other seeds
    go on, and the study ends saying which failed."""
    root = Path(root)
    run = seed_run(root, seed)
    try:
        run_pipeline(run, config_path, resume=(run / RECORD).is_file(), progress_bar=progress_bar,
                     stop_after=stop_after, seed=seed)
        row = seed_row(root, seed, wanted)
    except Exception as err:   # noqa: BLE001 - one seed's failure must not end the study
        row = {"seed": seed, "run": run.name, "status": "failed", "error": f"{type(err).__name__}: {err}",
               "wall_clock_s": None}
    return {**row, "host": os.uname().nodename}   # which node ran it


def read_study(root: Path) -> dict:
    """DIR/study.json; a missing or corrupt one is a one-line error."""
    path = Path(root) / STUDY_RECORD
    if not path.is_file():
        raise SkillswitchError(f"{path} does not exist: {root} holds no study")
    try:
        data = json.loads(path.read_text())
        assert isinstance(data, dict) and isinstance(data["seeds"], list) and isinstance(data["runs"], list)
        assert all(isinstance(r, dict) and {"seed", "run", "status"} <= set(r) for r in data["runs"])
        return data
    except (ValueError, KeyError, AssertionError):
        raise SkillswitchError(f"{path} is not a study record (corrupt or cut short)") from None


class Study:
    """The study in DIR: its seeds, recipe and record (study.json)."""

    def __init__(self, out: str | os.PathLike, seeds: list[int], config_path: str | os.PathLike | None = None,
                 resume: bool = False, executor: str = "serial", ray_address: str = "",
                 stop_after: str | None = None, progress_bar: bool = True):
        if executor not in STUDY_EXECUTORS:
            raise SkillswitchError(f"unknown study executor {executor!r}; valid: {', '.join(STUDY_EXECUTORS)}")
        if ray_address and executor != "ray":
            raise SkillswitchError("--ray-address applies with --executor ray only")
        check_seeds(list(seeds))
        self.root, self.seeds = Path(out), list(seeds)
        self.config_path = None if config_path is None else str(Path(config_path).resolve())
        self.config, base = pipeline_config(self.config_path)
        self.wanted = [s.name for s in stages_up_to(plan(self.config, base), stop_after)]
        self.recipe_sha = recipe_sha256(self.config_path)
        self.executor, self.ray_address, self.stop_after, self.progress_bar = executor, ray_address, stop_after, \
            progress_bar
        self.saved = self._check_resume(resume)
        self.started = self.saved["started"] if self.saved else _now()

    def _check_resume(self, resume: bool) -> dict | None:
        """The saved record to resume (None for a new study); refuses what would mix two studies."""
        record = self.root / STUDY_RECORD
        if not resume:
            if record.exists():
                raise SkillswitchError(f"{self.root} already holds a study; pass --resume to continue it or choose "
                                       "another --out")
            runs = [seed_run(self.root, s).name for s in self.seeds if (seed_run(self.root, s) / RECORD).exists()]
            if runs:
                raise SkillswitchError(f"{self.root} already holds a pipeline run ({runs[0]}) but no study; choose "
                                       "another --out")
            return None
        if not record.is_file():
            raise SkillswitchError(f"nothing to resume: {record} does not exist")
        saved = read_study(self.root)
        if saved["seeds"] != self.seeds:
            raise SkillswitchError(f"{self.root} is a study of seeds {','.join(map(str, saved['seeds']))}, not "
                                   f"{','.join(map(str, self.seeds))}: a study has one set of seeds; start another "
                                   "--out")
        if saved.get("recipe_sha256") != self.recipe_sha:
            raise SkillswitchError(f"{self.root} is a study of another recipe (sha256 "
                                   f"{str(saved.get('recipe_sha256'))[:12]}, this one {self.recipe_sha[:12]}): a "
                                   "study has one recipe; start another --out")
        return saved

    def write_record(self, rows: dict[int, dict], ended: str | None = None) -> dict:
        record = {"seeds": self.seeds, "recipe": self.config_path, "recipe_sha256": self.recipe_sha,
                  "executor": self.executor, "ray_address": self.ray_address or None, "stop_after": self.stop_after,
                  "started": self.started, "ended": ended, "runs": [rows[s] for s in self.seeds]}
        self.root.mkdir(parents=True, exist_ok=True)
        write_text_atomic(self.root / STUDY_RECORD, jsonio.dumps(record, indent=1) + "\n")
        return record

    def run(self) -> dict:
        """Every seed's pipeline to its end (or to --stop-after), finished seeds skipped; returns the record.
        Raises, after writing the record, if a seed failed."""
        rows = {s: seed_row(self.root, s, self.wanted) for s in self.seeds}
        todo = [s for s in self.seeds if rows[s]["status"] not in FINISHED]
        for s in self.seeds:
            if s not in todo:
                self._say(f"seed {s}: {rows[s]['status']} already, skipped")
        args = [(str(self.root), self.config_path, s, self.wanted, self.stop_after) for s in todo]

        def finished(i: int, row: dict) -> None:
            rows[row["seed"]] = row
            self.write_record(rows)
            self._say(f"seed {row['seed']}: {row['status']}" + (f" ({row['error']})" if row["error"] else ""))

        if self.executor == "serial":
            for i, arg in enumerate(args):
                rows[todo[i]] = {**rows[todo[i]], "status": "running"}
                self.write_record(rows)
                finished(i, run_seed(*arg, self.progress_bar))
        else:
            from skillswitch.learn.executors import make_executor

            for seed in todo:
                rows[seed] = {**rows[seed], "status": "running"}
            self.write_record(rows)
            # a local Ray gets at least the CPUs one seed asks for, else its task would never start
            options = {"ray_address": self.ray_address or None, "num_cpus_per_task": self.config.workers,
                       "num_cpus": max(os.cpu_count() or 1, self.config.workers)}
            with make_executor("ray", **options) as pool:
                pool.map(run_seed, [(*arg, False) for arg in args], on_result=finished)
        record = self.write_record(rows, ended=_now())
        failed = [r for r in record["runs"] if r["status"] == "failed"]
        if failed:
            raise SkillswitchError(f"{len(failed)} of {len(self.seeds)} seeds failed (see {self.root / STUDY_RECORD}): "
                                   f"seed {failed[0]['seed']}: {failed[0]['error']}")
        return record

    def _say(self, line: str) -> None:
        if self.progress_bar:
            print(f"study: {line}", flush=True)


def run_study(out: str | os.PathLike, seeds: list[int], config_path: str | os.PathLike | None = None,
              resume: bool = False, executor: str = "serial", ray_address: str = "", stop_after: str | None = None,
              progress_bar: bool = True) -> dict:
    """One pipeline per seed into out/seed-S (see the module); returns study.json's record."""
    return Study(out, seeds, config_path, resume, executor, ray_address, stop_after, progress_bar).run()


__all__ = ["STUDY_EXECUTORS", "STUDY_RECORD", "Study", "parse_seeds", "read_study", "run_seed", "run_study",
           "seed_row", "seed_run"]
