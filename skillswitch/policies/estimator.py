"""The saved velocity estimator: `estimator.npz` + `estimator.json`, numpy only.

    x  = the measured history, in `tasks.layout.ESTIMATOR_LAYOUT`'s blocks (66 values)
    v  = mlp((x - input_mean) / input_std) * output_std + output_mean      lin_vel_heading, m/s

`estimator.npz` holds the MLP's `w0, b0, ...` (ReLU between layers, see
`policies.gaussian.mlp_forward`); `estimator.json` the input and output layouts,
the normalisation, the hidden widths, where its training pairs came from (the
policies by the sha256 of their files, seeds, pairs, sensor model) and its
validation RMSE per gait.  `skillswitch train-estimator` writes it.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from skillswitch.errors import SkillswitchError
from skillswitch.npzio import load_npz, save_npz_atomic, write_text_atomic
from skillswitch.policies.gaussian import check_mlp, mlp_forward
from skillswitch.policies.saved import read_format_json
from skillswitch.tasks.layout import ESTIMATED_BLOCK, ESTIMATOR_LAYOUT, STATE_BLOCKS

FORMAT = "skillswitch-estimator/1"
OUTPUT_LAYOUT = [[ESTIMATED_BLOCK, dict(STATE_BLOCKS)[ESTIMATED_BLOCK]]]
NORMALISATION = ("input_mean", "input_std", "output_mean", "output_std")


@dataclass(frozen=True)
class VelocityEstimator:
    weights: dict[str, np.ndarray]
    metadata: dict
    path: Path | None = None

    @cached_property
    def _norm(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(self.metadata["normalisation"][k], np.float32) for k in NORMALISATION}

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """(N, 3) estimated lin_vel_heading for inputs `x` (N, 66)."""
        n = self._norm
        z = (np.asarray(x, np.float32) - n["input_mean"]) / n["input_std"]
        return mlp_forward(self.weights, z) * n["output_std"] + n["output_mean"]


def save_estimator(directory: str | os.PathLike, weights: dict[str, np.ndarray], metadata: dict) -> Path:
    """Write `estimator.npz` and `estimator.json` into `directory`, each atomically."""
    directory = Path(directory)
    save_npz_atomic(directory / "estimator.npz", weights)
    write_text_atomic(directory / "estimator.json", json.dumps({"format": FORMAT, **metadata}, indent=2))
    return directory


def load_estimator(path: str | os.PathLike) -> VelocityEstimator:
    """Load an estimator folder, checking its input layout against today's, the normalisation and the weights."""
    directory = Path(path)
    json_path = directory / "estimator.json"
    meta = read_format_json(json_path, FORMAT, "estimator metadata", missing="velocity estimator")
    if meta.get("input_layout") != ESTIMATOR_LAYOUT.to_list():
        raise SkillswitchError(f"{json_path}: input_layout {meta.get('input_layout')} is not this code's estimator "
                               f"input {ESTIMATOR_LAYOUT.to_list()}")
    if meta.get("output_layout") != OUTPUT_LAYOUT:
        raise SkillswitchError(f"{json_path}: output_layout {meta.get('output_layout')} is not {OUTPUT_LAYOUT}")
    norm = meta.get("normalisation")
    widths = {"input_mean": ESTIMATOR_LAYOUT.dim, "input_std": ESTIMATOR_LAYOUT.dim, "output_mean": 3, "output_std": 3}
    for key, width in widths.items():
        values = np.asarray((norm or {}).get(key, []), dtype=object)
        if (values.shape != (width,) or not all(isinstance(v, (int, float)) and np.isfinite(v) for v in values)
                or (key.endswith("std") and not all(v > 0 for v in values))):
            raise SkillswitchError(f"{json_path}: normalisation.{key} must be {width} finite numbers"
                                   + (" > 0" if key.endswith("std") else ""))
    weights = load_npz(directory / "estimator.npz")
    hidden = meta.get("hidden")
    check_mlp(weights, ESTIMATOR_LAYOUT.dim, 3, f"estimator weights {directory / 'estimator.npz'}",
              hidden=tuple(hidden) if isinstance(hidden, list) else None)
    return VelocityEstimator(weights, meta, directory)
