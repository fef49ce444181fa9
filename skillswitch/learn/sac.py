"""Soft Actor-Critic (Haarnoja et al. 2018) in JAX and optax: the learner state, its losses and updates.

All learner state is one pytree, `SACState`: network parameters, target critic
parameters, the three optimizer states, the log-temperature, the update counter
and the PRNG key. The hyperparameters and network sizes ride along as static
(non-array) fields of that pytree, so `update_many(state, batches)` needs no
other argument and `jax.jit` specialises on them.  The networks are in
`learn.sac_networks`, the learner's files (save, load, warm start, export) in
`learn.sac_io`.

One SAC update, in order: critic step towards the soft Bellman target of the
target critics, actor step against the freshly updated critics, temperature
step towards the target entropy, Polyak update of the target critics.
`update_many` runs K such updates in one jitted call with `jax.lax.scan`.

The state passed to `update_many` is donated: its buffers are reused for the
result, so keep only the returned state (use `copy_state` to branch one).

The actor is a flax module stored as a static field (`state.actor`): by
default the MLP `Actor` built from the config; `init(..., actor=, frozen=)`
takes any module called as `actor.apply(params, obs, frozen)` returning the
pre-tanh (mean, log_std), e.g. the multi-skill composite of
`skillswitch.policies.composite.make_composite_actor`. `frozen` (e.g. the five
expert networks) is a pytree of arrays that rides in the state as data: saved,
copied and passed into the jitted update with it, but never differentiated nor
given optimizer state (so neither Adam nor weight decay touches it).  A batch
may carry `actor_inputs` / `next_actor_inputs`: per-transition arrays the actor
takes as a third argument, `actor.apply(params, obs, frozen, inputs)` (the
composite's experts' outputs, computed once per transition instead of on every
sampled batch); acting passes none.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from functools import partial
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

from skillswitch.errors import SkillswitchError
from skillswitch.learn.sac_config import SACConfig
from skillswitch.learn.sac_networks import Actor, TwinQ, default_actor, twin_critic

__all__ = ["Actor", "Batch", "SACConfig", "SACState", "TwinQ", "act", "acting_copy", "actor_distribution",
           "actor_intermediates", "copy_state", "init", "optimizers", "squashed_gaussian_log_prob",
           "target_entropy", "update_many"]


@struct.dataclass
class SACState:
    """The whole learner as one pytree; `config`, `obs_dim`, `act_dim` and `actor` are static."""

    actor_params: Any
    critic_params: Any          # the twin critics' flax variables ({"params": ...})
    target_critic_params: Any
    actor_opt_state: Any
    critic_opt_state: Any
    alpha_opt_state: Any
    log_alpha: jax.Array
    step: jax.Array
    key: jax.Array
    # Non-trained arrays the actor receives as `actor.apply(params, obs, frozen)`;
    # None (no leaves) for the default actor, so old checkpoints keep their layout.
    frozen: Any
    config: SACConfig = struct.field(pytree_node=False)
    obs_dim: int = struct.field(pytree_node=False)
    act_dim: int = struct.field(pytree_node=False)
    actor: nn.Module = struct.field(pytree_node=False)   # a hashable flax dataclass


class Batch(NamedTuple):
    """Transitions for SAC, leading axes (K, batch) in `update_many`.

    `terminated` is 1.0 only where the episode truly ended (fall, goal);
    time-limit truncations are 0.0 so the target bootstraps through them.
    """

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    terminated: jax.Array
    # what the actor takes besides obs / next_obs, precomputed per transition (the module docstring)
    actor_inputs: jax.Array | None = None
    next_actor_inputs: jax.Array | None = None

    @classmethod
    def of(cls, batches: Mapping[str, Any]) -> "Batch":
        """The fields of `batches` (a dict of arrays, `ReplayBuffer.sample`'s); the optional ones may be absent."""
        return cls(*(batches[name] if name not in cls._field_defaults else batches.get(name) for name in cls._fields))


def _apply_actor(actor: nn.Module, params: Any, frozen: Any, obs: jax.Array, inputs: jax.Array | None = None,
                 **kwargs: Any) -> Any:
    """`actor.apply(params, obs[, frozen[, inputs]])`: the frozen pytree is an argument, never differentiated."""
    if frozen is None:
        return actor.apply(params, obs, **kwargs)
    if inputs is None:
        return actor.apply(params, obs, jax.lax.stop_gradient(frozen), **kwargs)
    return actor.apply(params, obs, jax.lax.stop_gradient(frozen), inputs, **kwargs)


def optimizers(config: SACConfig) -> tuple[optax.GradientTransformation, ...]:
    """Actor, critic and temperature optimizers.

    The temperature gets plain Adam: weight decay would pull log-alpha towards
    alpha = 1, which is not a regulariser of anything.
    """
    net = optax.adamw(config.lr, weight_decay=config.weight_decay)
    return net, net, optax.adam(config.lr)


def target_entropy(state: SACState) -> float:
    """The entropy the temperature steers the policy towards."""
    c = state.config
    return -float(state.act_dim) if c.target_entropy is None else c.target_entropy


def squashed_gaussian_log_prob(u: jax.Array, mean: jax.Array, log_std: jax.Array) -> jax.Array:
    """Log-density of `a = tanh(u)` where `u ~ N(mean, exp(log_std)^2)`, summed over the last axis.

    Change of variables: log p(a) = log N(u) - sum log(1 - tanh(u)^2), with
    log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)) to stay finite for large |u|.
    """
    z = (u - mean) * jnp.exp(-log_std)
    gaussian = -0.5 * jnp.square(z) - log_std - 0.5 * jnp.log(2.0 * jnp.pi)
    log_det = 2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u))
    return jnp.sum(gaussian - log_det, axis=-1)


def _sample_action(actor: nn.Module, params: Any, frozen: Any, obs: jax.Array,
                   key: jax.Array, inputs: jax.Array | None = None) -> tuple[jax.Array, jax.Array]:
    """A reparameterised squashed-Gaussian action and its log-probability.

    `u = mean + std * eps` with `eps = normal(key, mean.shape)`, action `tanh(u)`.
    """
    mean, log_std = _apply_actor(actor, params, frozen, obs, inputs)
    u = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape, mean.dtype)
    return jnp.tanh(u), squashed_gaussian_log_prob(u, mean, log_std)


def init(key: jax.Array, obs_dim: int, act_dim: int,
         config: SACConfig = SACConfig(), actor: nn.Module | None = None,
         frozen: Any = None) -> SACState:
    """A fresh learner: random networks, target critics equal to the critics, alpha = init_alpha.

    `actor` (default: the MLP `Actor` of `config.hidden`) is any flax module
    mapping obs (n, obs_dim) to the pre-tanh (mean, log_std), each (n, act_dim);
    with `frozen` given it is called `actor.apply(params, obs, frozen)`. Only
    the module's own parameters are trained; `frozen` (a pytree of arrays,
    copied into float32/int jax arrays) is stored in the state unchanged.
    `config.hidden` still sizes the critics. Create a custom module once and
    reuse it: jit caches (and `sac_io.load_state` templates) compare it by value.
    """
    actor, frozen = _checked_actor(config, act_dim, actor, frozen)
    k_actor, k_critic, k_state = jax.random.split(key, 3)
    obs = jnp.zeros((1, obs_dim), jnp.float32)
    action = jnp.zeros((1, act_dim), jnp.float32)
    actor_params = _apply_init(actor, k_actor, obs, frozen)
    mean, log_std = _apply_actor(actor, actor_params, frozen, obs)
    if mean.shape != (1, act_dim) or log_std.shape != (1, act_dim):
        raise SkillswitchError(
            f"sac.init: the actor returns mean {mean.shape} and log_std {log_std.shape} "
            f"for obs (1, {obs_dim}), expected (1, {act_dim}) each")
    critic_params = dict(twin_critic(config).init(k_critic, obs, action))
    log_alpha = jnp.asarray(math.log(config.init_alpha), jnp.float32)
    actor_tx, critic_tx, alpha_tx = optimizers(config)
    state = SACState(
        actor_params=actor_params, critic_params=critic_params, target_critic_params=critic_params,
        actor_opt_state=actor_tx.init(actor_params), critic_opt_state=critic_tx.init(critic_params["params"]),
        alpha_opt_state=alpha_tx.init(log_alpha), log_alpha=log_alpha, step=jnp.zeros((), jnp.int32),
        key=k_state, frozen=frozen, config=config, obs_dim=obs_dim, act_dim=act_dim, actor=actor)
    # Every leaf gets its own buffer: `update_many` donates them, and a buffer
    # shared by two leaves (critic and target here) cannot be donated twice.
    return copy_state(state)


def _checked_actor(config: SACConfig, act_dim: int, actor: nn.Module | None, frozen: Any) -> tuple[nn.Module, Any]:
    """`init`'s actor module (default: the MLP) and its frozen arrays as jax arrays."""
    if actor is None:
        if frozen is not None:
            raise SkillswitchError("sac.init: `frozen` arrays need an `actor` module that takes them")
        return default_actor(config, act_dim), None
    if not isinstance(actor, nn.Module):
        raise SkillswitchError(f"sac.init: actor must be a flax.linen Module, got {type(actor).__name__}")
    return actor, None if frozen is None else jax.tree.map(jnp.asarray, frozen)


def _apply_init(actor: nn.Module, key: jax.Array, obs: jax.Array, frozen: Any) -> Any:
    """The actor's trainable variables only ("params"; sown intermediates are dropped)."""
    variables = actor.init(key, obs) if frozen is None else actor.init(key, obs, frozen)
    return {"params": variables["params"]}


def acting_copy(state: SACState, device: Any) -> SACState:
    """What `act` reads of `state` (actor, frozen arrays, config), on `device`: a behaviour policy
    that acts there while `state`'s next updates compute on another device."""
    light = state.replace(critic_params=None, target_critic_params=None, actor_opt_state=None,
                          critic_opt_state=None, alpha_opt_state=None)
    return jax.device_put(light, device, may_alias=False)   # its own buffers: `update_many` donates the state's


def copy_state(state: SACState) -> SACState:
    """A deep copy with fresh buffers, independent of `state` under donation."""
    return jax.tree.map(lambda x: jnp.array(x, copy=True), state)


@partial(jax.jit, static_argnames="deterministic")
def act(state: SACState, obs: jax.Array, key: jax.Array | None,
        deterministic: bool = False) -> jax.Array:
    """Actions in [-1, 1] for `obs` of shape (obs_dim,) or (n, obs_dim), in float32.

    Deterministic mode returns tanh of the mean and ignores `key` (None is fine).
    """
    mean, log_std = _apply_actor(state.actor, state.actor_params, state.frozen, obs)
    if deterministic:
        return jnp.tanh(mean)
    return jnp.tanh(mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape, mean.dtype))


@jax.jit
def actor_distribution(state: SACState, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The actor's pre-tanh Gaussian (mean, log_std) for `obs`."""
    return _apply_actor(state.actor, state.actor_params, state.frozen, obs)


@jax.jit
def actor_intermediates(state: SACState, obs: jax.Array) -> dict[str, Any]:
    """What the actor `sow`s into "intermediates" for `obs`, as a dict (empty for the default actor).

    Flax sows a tuple per name: the composite's gating weights (n, 5) are
    `actor_intermediates(state, obs)["expert_weights"][0]`.
    """
    _, variables = _apply_actor(state.actor, state.actor_params, state.frozen, obs, mutable=["intermediates"])
    return dict(variables.get("intermediates", {}))


def _critic_step(state: SACState, batch: Batch, key: jax.Array) -> tuple[Any, Any, jax.Array, jax.Array]:
    """The critics' step towards the soft Bellman target, pessimistic over the target twins:
    (critic params, critic optimizer state, loss, Q of the batch)."""
    config, critic = state.config, twin_critic(state.config)
    _, critic_tx, _ = optimizers(config)
    next_action, next_logp = _sample_action(state.actor, state.actor_params, state.frozen, batch.next_obs, key,
                                            batch.next_actor_inputs)
    next_q = critic.apply(state.target_critic_params, batch.next_obs, next_action)
    discount = config.gamma * (1.0 - batch.terminated)
    target = jax.lax.stop_gradient(
        batch.reward + discount * (jnp.min(next_q, axis=0) - jnp.exp(state.log_alpha) * next_logp))

    def critic_loss(params):
        q = critic.apply({"params": params}, batch.obs, batch.action)
        return jnp.sum(jnp.mean(jnp.square(q - target), axis=-1)), q

    params = state.critic_params["params"]
    (loss, q), grads = jax.value_and_grad(critic_loss, has_aux=True)(params)
    updates, opt_state = critic_tx.update(grads, state.critic_opt_state, params)
    return {"params": optax.apply_updates(params, updates)}, opt_state, loss, q


def _actor_and_temperature_step(state: SACState, critic_params: Any, obs: jax.Array, key: jax.Array,
                                inputs: jax.Array | None = None) -> tuple:
    """The actor's step against `critic_params` and the temperature's towards the target entropy:
    (actor params, actor optimizer state, log alpha, alpha optimizer state, actor loss, entropy)."""
    actor_tx, _, alpha_tx = optimizers(state.config)
    critic, alpha = twin_critic(state.config), jnp.exp(state.log_alpha)

    def actor_loss(params):
        action, logp = _sample_action(state.actor, params, state.frozen, obs, key, inputs)
        q_pi = jnp.min(critic.apply(critic_params, obs, action), axis=0)
        return jnp.mean(alpha * logp - q_pi), logp

    (loss, logp), grads = jax.value_and_grad(actor_loss, has_aux=True)(state.actor_params)
    updates, actor_opt_state = actor_tx.update(grads, state.actor_opt_state, state.actor_params)
    actor_params = optax.apply_updates(state.actor_params, updates)
    # d/d(log alpha) of -log_alpha * mean(logp + target_entropy).
    entropy = -jnp.mean(logp)
    updates, alpha_opt_state = alpha_tx.update(entropy - target_entropy(state), state.alpha_opt_state,
                                               state.log_alpha)
    return actor_params, actor_opt_state, optax.apply_updates(state.log_alpha, updates), alpha_opt_state, loss, entropy


def _update(state: SACState, batch: Batch) -> tuple[SACState, dict[str, jax.Array]]:
    """One SAC update (critic, actor, temperature, target critics)."""
    config = state.config
    key, k_next, k_pi = jax.random.split(state.key, 3)
    critic_params, critic_opt_state, critic_loss, q = _critic_step(state, batch, k_next)

    def actor_step(_):
        return _actor_and_temperature_step(state, critic_params, batch.obs, k_pi, batch.actor_inputs)

    def unchanged(_):   # NaN metrics: update_many averages the steps that did update
        nan = jnp.full((), jnp.nan, jnp.float32)
        return state.actor_params, state.actor_opt_state, state.log_alpha, state.alpha_opt_state, nan, nan

    if config.policy_delay == 1:
        outcome = actor_step(None)
    else:   # the actor's half of the update's arithmetic, on every policy_delay-th step only
        outcome = jax.lax.cond(state.step % config.policy_delay == 0, actor_step, unchanged, None)
    actor_params, actor_opt_state, log_alpha, alpha_opt_state, actor_loss, entropy = outcome
    new_state = state.replace(
        actor_params=actor_params, critic_params=critic_params,
        target_critic_params=optax.incremental_update(critic_params, state.target_critic_params, config.tau),
        actor_opt_state=actor_opt_state, critic_opt_state=critic_opt_state, alpha_opt_state=alpha_opt_state,
        log_alpha=log_alpha, step=state.step + 1, key=key)
    metrics = {"critic_loss": critic_loss, "actor_loss": actor_loss, "alpha": jnp.exp(state.log_alpha),
               "entropy": entropy, "mean_q": jnp.mean(q)}
    return new_state, metrics


@partial(jax.jit, donate_argnums=0)
def _update_many(state: SACState, batches: Batch) -> tuple[SACState, dict[str, jax.Array]]:
    state, metrics = jax.lax.scan(_update, state, batches)
    return state, jax.tree.map(jnp.nanmean, metrics)


def update_many(state: SACState, batches: Mapping[str, Any]) -> tuple[SACState, dict[str, jax.Array]]:
    """Run K SAC updates in one jitted call, one per leading-axis slice of `batches`.

    `batches` maps obs (K, B, obs_dim), action (K, B, act_dim), reward (K, B),
    next_obs (K, B, obs_dim) and terminated (K, B) to float32 arrays, and optionally
    actor_inputs / next_actor_inputs (K, B, ...); other keys (e.g. reward components
    from the replay buffer) are ignored. Returns the new
    state and the metrics averaged over the K updates. `state` is donated and must
    not be used afterwards.
    """
    return _update_many(state, Batch.of(batches))
