"""A run directory's checkpoints, for every trainer (SAC skills, the composite, the estimator).

  checkpoint/epoch-N/  learner.npz (the trainer's learner), progress.json (counters, generator
                       states, the last summary), replay.npz and trainee.npz where there are any
  checkpoint/latest    names the newest complete folder; the one before it is kept too, so one
                       unreadable checkpoint does not lose the run
"""
from __future__ import annotations

import json
import os
import shutil
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from skillswitch.errors import SkillswitchError
from skillswitch.npzio import load_npz, save_npz_atomic, write_text_atomic

KEPT_CHECKPOINTS = 2

SaveLearner = Callable[[Path, Any], None]   # (path, learner) -> None, e.g. `sac_io.save_state`
LoadLearner = Callable[[Path, Any], Any]    # (path, template) -> learner, e.g. `sac_io.load_state`


def write_checkpoint(out: Path, epoch: int, learner: Any, save_learner: SaveLearner, progress: dict,
                     replay=None, trainee_state: dict[str, np.ndarray] | None = None) -> None:
    """Write checkpoint folder `epoch-N` of run directory `out`, then point `latest` at it: a crash
    mid-write leaves `latest` on the previous complete checkpoint.  `save_learner(path, learner)`
    writes the learner; `replay` (a buffer with `state_dict`) and `trainee_state` are written when
    given.  The newest KEPT_CHECKPOINTS complete folders stay."""
    root = Path(out) / "checkpoint"
    folder = root / f"epoch-{epoch:05d}"
    if folder.exists():
        shutil.rmtree(folder)
    save_learner(folder / "learner.npz", learner)
    if replay is not None:
        save_npz_atomic(folder / "replay.npz", replay.state_dict())
    if trainee_state:
        save_npz_atomic(folder / "trainee.npz", trainee_state)
    write_text_atomic(folder / "progress.json", json.dumps({**progress, "replay_saved": replay is not None}))
    write_text_atomic(root / "latest", folder.name)
    # every folder before this one was `latest` once, so it is complete
    older = sorted(p for p in root.glob("epoch-*") if p.name < folder.name)
    for old in older[:max(len(older) - (KEPT_CHECKPOINTS - 1), 0)]:
        shutil.rmtree(old, ignore_errors=True)


def has_checkpoint(out: str | os.PathLike) -> bool:
    """Whether run directory `out` holds a complete checkpoint (`checkpoint/latest` names one)."""
    return (Path(out) / "checkpoint" / "latest").is_file()


def latest_checkpoint(out: str | os.PathLike) -> Path:
    """The newest complete checkpoint folder of run directory `out`."""
    if not has_checkpoint(out):
        raise SkillswitchError(f"nothing to resume: no checkpoint in {out}")
    folder = Path(out) / "checkpoint"
    return folder / (folder / "latest").read_text().strip()


def _resumable_checkpoints(out: Path) -> list[Path]:
    """The complete checkpoint folders of `out`, newest first: `latest`, then the ones before it."""
    newest = latest_checkpoint(out)
    older = sorted((p for p in (out / "checkpoint").glob("epoch-*") if p.name < newest.name), reverse=True)
    return [newest, *older]


def _read_checkpoint_folder(folder: Path, template: Any, load_learner: LoadLearner, replay) -> tuple:
    try:
        progress = json.loads((folder / "progress.json").read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise SkillswitchError(f"corrupt checkpoint {folder}: {err}") from None
    if not isinstance(progress, dict):
        raise SkillswitchError(f"corrupt checkpoint {folder}: progress.json is not an object")
    learner = load_learner(folder / "learner.npz", template)
    if progress.get("replay_saved"):
        replay.load_state_dict(load_npz(folder / "replay.npz"))
    trainee_state = load_npz(folder / "trainee.npz") if (folder / "trainee.npz").is_file() else {}
    return learner, progress, trainee_state


def read_checkpoint(out: str | os.PathLike, template: Any, load_learner: LoadLearner,
                    replay=None) -> tuple[Any, dict, dict[str, np.ndarray]]:
    """(learner, progress, trainee state) of the newest checkpoint of `out` that reads back whole;
    says so on stderr when it had to fall back to an older one, and raises when none does.
    `load_learner(path, template)` reads the learner; `replay` is refilled if the checkpoint
    saved its buffer."""
    errors = []
    for folder in _resumable_checkpoints(Path(out)):
        try:
            loaded = _read_checkpoint_folder(folder, template, load_learner, replay)
        except SkillswitchError as err:
            errors.append(str(err))
            continue
        if errors:
            print(f"skillswitch: warning: {errors[0]}; resuming from {folder.name} instead", file=sys.stderr)
        return loaded
    raise SkillswitchError(f"no readable checkpoint in {Path(out) / 'checkpoint'}: {errors[0]}")


def learner_path(source: str | os.PathLike) -> Path:
    """The learner.npz that `init_from` names: a run directory, a checkpoint folder or the file itself."""
    source = Path(source)
    if source.is_file():
        return source
    if (source / "learner.npz").is_file():
        return source / "learner.npz"
    if has_checkpoint(source):
        return latest_checkpoint(source) / "learner.npz"
    raise SkillswitchError(f"init_from {str(source)!r} is not a run directory, checkpoint folder or learner.npz")
