"""The Gaussian expert as plain numpy: forward pass of an exported SAC actor.

Weights come from `skillswitch.learn.sac.export_actor` (or a saved `.npz`):
`w0, b0, ..., wL, bL` with ReLU between layers, the last layer giving the
pre-tanh mean and log-std concatenated, and 0-d `log_std_min` / `log_std_max`.
The outputs stay pre-tanh so experts can be composed (MCP) before squashing.
Imports numpy only.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np


def mlp_forward(weights: Mapping[str, np.ndarray], x, xp=np):
    """ReLU MLP with layers w0, b0, ..., wL, bL (no activation after the last).

    `xp` is the array module: numpy here; jax.numpy where a frozen expert runs
    inside the multi-skill policy's jitted learner."""
    n_layers = sum(1 for name in weights if name.startswith("w"))
    for i in range(n_layers):
        x = x @ weights[f"w{i}"] + weights[f"b{i}"]
        if i < n_layers - 1:
            x = xp.maximum(x, 0.0)
    return x


def numpy_actor_forward(weights: Mapping[str, np.ndarray],
                        obs: np.ndarray, xp=np) -> tuple[np.ndarray, np.ndarray]:
    """Pre-tanh mean and clipped log-std for `obs` of shape (obs_dim,) or (n, obs_dim)."""
    mean, log_std = xp.split(mlp_forward(weights, xp.asarray(obs, np.float32), xp), 2, axis=-1)
    return mean, xp.clip(log_std, weights["log_std_min"], weights["log_std_max"])


def check_mlp(weights: Mapping[str, np.ndarray], n_in: int, n_out: int, source: str,
              hidden: tuple[int, ...] | None = None, scalars: tuple[str, ...] = ()) -> None:
    """Raise `SkillswitchError` unless `weights` is exactly an MLP `w0, b0, ..., wL, bL` from
    `n_in` to `n_out` (with `hidden` widths where the metadata records them) plus the 0-d
    `scalars`, every array of a floating dtype and finite.  `source` names the file."""
    from skillswitch.errors import SkillswitchError

    n_layers = sum(1 for name in weights if name.startswith("w"))
    expected = {f"{p}{i}" for i in range(n_layers) for p in "wb"} | set(scalars)
    if n_layers == 0 or set(weights) != expected:
        extra, missing = sorted(set(weights) - expected), sorted(expected - set(weights))
        raise SkillswitchError(f"{source} is not an MLP's weights: "
                               + "; ".join(s for s in (f"unexpected {', '.join(extra)}" if extra else "",
                                                       f"missing {', '.join(missing)}" if missing else "") if s))
    for name, array in weights.items():
        if not np.issubdtype(array.dtype, np.floating):
            raise SkillswitchError(f"{source}: array {name!r} has dtype {array.dtype}, not floating point")
        if not np.isfinite(array).all():
            raise SkillswitchError(f"{source}: array {name!r} holds NaN or infinite values")
    for name in scalars:
        if weights[name].shape != ():
            raise SkillswitchError(f"{source}: {name!r} must be a scalar, has shape {weights[name].shape}")
    width = n_in
    for i in range(n_layers):
        w, b = weights[f"w{i}"], weights[f"b{i}"]
        if w.ndim != 2 or w.shape[0] != width or b.shape != (w.shape[1],):
            raise SkillswitchError(f"{source}: layer {i} has w{i} {w.shape} and b{i} {b.shape}, needs ({width}, k) and (k,)")
        width = w.shape[1]
    if width != n_out:
        raise SkillswitchError(f"{source}: the last layer gives {width} outputs, needs {n_out}")
    widths = tuple(weights[f"w{i}"].shape[1] for i in range(n_layers - 1))
    if hidden is not None and widths != tuple(hidden):
        raise SkillswitchError(f"{source}: hidden layers {list(widths)}, its metadata records {list(hidden)}")
