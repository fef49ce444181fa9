"""The composite policy as a flax module, for the SAC learner.

A module-level class (not one made inside a function) so a learner state holding it
pickles by reference: CMA-ES candidates travel to process and Ray workers with it.
The computation is `skillswitch.policies.composite.composite_gaussian`'s, on jax.numpy.
"""
from __future__ import annotations

import flax.linen as nn
import jax.numpy as jnp

from skillswitch.policies.composite import expert_gaussians, unpack_expert_gaussians
from skillswitch.policies.mcp import compose
from skillswitch.tasks.goal import EXPERTS


class CompositeActor(nn.Module):
    """Gating MLP (its own parameters) over frozen experts passed in as data."""

    hidden: tuple[int, ...]
    weighting: str
    inputs: tuple[tuple[int, ...], ...]  # each expert's observation indices (`composite.expert_inputs`)
    gating_input: tuple[int, ...]        # the gating network's (`composite.gating_inputs`)

    @nn.compact
    def __call__(self, obs, experts, packed_experts=None):
        """`packed_experts`: the experts' Gaussians on `obs` already computed
        (`policies.composite.packed_expert_gaussians`, as the replay buffer keeps them), else
        the experts run here."""
        x = obs[..., jnp.asarray(self.gating_input)]
        for width in self.hidden:
            x = nn.relu(nn.Dense(width)(x))
        weights = nn.softmax(nn.Dense(len(EXPERTS))(x))
        self.sow("intermediates", "expert_weights", weights)
        if packed_experts is None:
            means, log_stds = expert_gaussians(experts, obs, jnp, self.inputs)
        else:
            means, log_stds = unpack_expert_gaussians(packed_experts, len(EXPERTS), jnp)
        return compose(means, log_stds, weights, self.weighting, jnp)
