"""Multiplicative composition of Gaussian experts (MCP, Peng et al. 2019).

pi(a | s, g) is proportional to prod_i pi_i(a | s)^{w_i(s, g)}.  A weighted
product of Gaussians is a Gaussian whose precision is the weighted sum of the
experts' precisions:

    1 / sigma^2 = sum_i w_i / sigma_i^2,   mu = sigma^2 sum_i w_i mu_i / sigma_i^2   ("product", default)

The paper prints the same formula with sigma_i in place of sigma_i^2 and
sigma = (sum w_i / sigma_i)^-1 ("paper"); it is kept for ablations.  The
composition acts on each expert's pre-tanh Gaussian, per action dimension;
the tanh squash comes after.  Written against an array module `xp` (numpy or
jax.numpy) so the numpy runtime and the JAX learner share one definition.
"""
from __future__ import annotations

import numpy as np

WEIGHTINGS = ("product", "paper")
# each weighting as metadata states it (multiskill.json, the ONNX export)
FORMULAS = {"product": "1/sigma^2 = sum_i w_i / sigma_i^2, mu = sigma^2 sum_i w_i mu_i / sigma_i^2",
            "paper": "1/sigma = sum_i w_i / sigma_i, mu = sigma sum_i w_i mu_i / sigma_i"}


def compose(means, log_stds, weights, weighting: str = "product", xp=np):
    """Compose E experts.

    means, log_stds: (E, ..., A) pre-tanh Gaussians of each expert;
    weights: (..., E) non-negative gating weights.  Returns (mean, log_std) of shape (..., A).
    """
    w = xp.moveaxis(weights, -1, 0)[..., None]           # (E, ..., 1)
    if weighting == "product":
        precision = w * xp.exp(-2.0 * log_stds)           # w_i / sigma_i^2
        total = precision.sum(axis=0)
        mean = (precision * means).sum(axis=0) / total
        return mean, -0.5 * xp.log(total)
    if weighting == "paper":
        inv = w * xp.exp(-log_stds)                       # w_i / sigma_i
        total = inv.sum(axis=0)
        mean = (inv * means).sum(axis=0) / total
        return mean, -xp.log(total)
    raise ValueError(f"unknown MCP weighting {weighting!r}; valid: {', '.join(WEIGHTINGS)}")
