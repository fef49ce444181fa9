"""SAC's networks (flax.linen): the MLP actor and the twin critics.

The actor maps an observation to the pre-tanh Gaussian's mean and clipped log-std; the
twin critics are one `nn.vmap`-ed `QNetwork` (parameters stacked on axis 0), so each
layer is one batched matmul instead of two small ones.
"""
from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp

from skillswitch.learn.sac_config import SACConfig


class Actor(nn.Module):
    """MLP from observation to the pre-tanh Gaussian's mean and clipped log-std."""

    hidden: tuple[int, ...]
    act_dim: int
    log_std_min: float
    log_std_max: float

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        x = obs
        for width in self.hidden:
            x = nn.relu(nn.Dense(width)(x))
        mean, log_std = jnp.split(nn.Dense(2 * self.act_dim)(x), 2, axis=-1)
        return mean, jnp.clip(log_std, self.log_std_min, self.log_std_max)


class QNetwork(nn.Module):
    """MLP from (observation, action) to one Q value, optionally LayerNorm after each Dense."""

    hidden: tuple[int, ...]
    layernorm: bool

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        x = jnp.concatenate([obs, action], axis=-1)
        for width in self.hidden:
            x = nn.Dense(width)(x)
            if self.layernorm:
                x = nn.LayerNorm()(x)
            x = nn.relu(x)
        return nn.Dense(1)(x)[..., 0]


# Both critics as one module with stacked parameters; output shape (2, batch).
TwinQ = nn.vmap(QNetwork, variable_axes={"params": 0}, split_rngs={"params": True},
                in_axes=None, out_axes=0, axis_size=2)


def default_actor(config: SACConfig, act_dim: int) -> Actor:
    """The MLP actor of `config.hidden`."""
    return Actor(config.hidden, act_dim, config.log_std_min, config.log_std_max)


def twin_critic(config: SACConfig) -> nn.Module:
    """The twin critics of `config.hidden`."""
    return TwinQ(config.hidden, config.critic_layernorm)
