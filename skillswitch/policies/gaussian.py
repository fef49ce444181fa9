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
