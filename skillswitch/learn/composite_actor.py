"""The composite policy as a flax module, for the SAC learner.

A module-level class (not one made inside a function) so a learner state holding it
pickles by reference: CMA-ES candidates travel to process and Ray workers with it.
The computation is `skillswitch.policies.composite.composite_gaussian`'s, on jax.numpy.
"""
from __future__ import annotations

import flax.linen as nn
import jax.numpy as jnp

from skillswitch.policies.gaussian import numpy_actor_forward
from skillswitch.policies.mcp import compose
from skillswitch.tasks.goal import EXPERTS


class CompositeActor(nn.Module):
    """Gating MLP (its own parameters) over frozen experts passed in as data."""

    hidden: tuple[int, ...]
    weighting: str
    inputs: tuple[tuple[int, ...], ...]  # each expert's observation indices (`composite.expert_inputs`)
    gating_input: tuple[int, ...]        # the gating network's (`composite.gating_inputs`)

    @nn.compact
    def __call__(self, obs, experts):
        x = obs[..., jnp.asarray(self.gating_input)]
        for width in self.hidden:
            x = nn.relu(nn.Dense(width)(x))
        weights = nn.softmax(nn.Dense(len(EXPERTS))(x))
        self.sow("intermediates", "expert_weights", weights)
        means, log_stds = [], []
        for expert, idx in zip(experts, self.inputs):
            mean, log_std = numpy_actor_forward(expert, obs[..., jnp.asarray(idx)], jnp)
            means.append(mean)
            log_stds.append(log_std)
        return compose(jnp.stack(means), jnp.stack(log_stds), weights, self.weighting, jnp)
