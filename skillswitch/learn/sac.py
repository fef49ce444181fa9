"""Soft Actor-Critic (Haarnoja et al. 2018) in JAX, optax and flax.linen.

All learner state is one pytree, `SACState`: network parameters, target critic
parameters, the three optimizer states, the log-temperature, the update counter
and the PRNG key. The hyperparameters and network sizes ride along as static
(non-array) fields of that pytree, so `update_many(state, batches)` needs no
other argument and `jax.jit` specialises on them.

One SAC update, in order: critic step towards the soft Bellman target of the
target critics, actor step against the freshly updated critics, temperature
step towards the target entropy, Polyak update of the target critics.
`update_many` runs K such updates in one jitted call with `jax.lax.scan`.
The twin critics are one `nn.vmap`-ed module (parameters stacked on axis 0).
With `config.crossq` (CrossQ, Bhatt et al. 2024) the critics are batch-renormalised,
score (s, a) and (s', a') in one forward pass and bootstrap from themselves: there are
no target critics and no Polyak step.

The state passed to `update_many` is donated: its buffers are reused for the
result, so keep only the returned state (use `copy_state` to branch one).

The actor is a flax module stored as a static field (`state.actor`): by
default the MLP `Actor` built from the config; `init(..., actor=, frozen=)`
takes any module called as `actor.apply(params, obs, frozen)` returning the
pre-tanh (mean, log_std), e.g. the multi-skill composite of
`skillswitch.policies.composite.make_composite_actor`. `frozen` (e.g. the five
expert networks) is a pytree of arrays that rides in the state as data: saved,
copied and passed into the jitted update with it, but never differentiated nor
given optimizer state (so neither Adam nor weight decay touches it).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from functools import partial
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from skillswitch.errors import SkillswitchError
from skillswitch.learn.sac_config import SACConfig
from skillswitch.npzio import load_npz, save_npz_atomic


@jax.custom_vjp
def bf16_matmul(x: jax.Array, w: jax.Array) -> jax.Array:
    """`x @ w` (last axis of x with first of w) from bfloat16 products summed in float32.

    With AVX512-BF16/AMX the forward and input-gradient products run ~3.5x
    faster than float32 (XLA:CPU, 128x256 @ 256x256). The weight gradient
    contracts over the batch axis of both operands, a layout XLA:CPU's bfloat16
    kernels do not take (XLA upcasts such a dot or rejects it), so it stays float32.
    """
    return _bf16_dot(x, w, x.ndim - 1, 0)


def _bf16_dot(a: jax.Array, b: jax.Array, a_axis: int, b_axis: int) -> jax.Array:
    return jax.lax.dot_general(a.astype(jnp.bfloat16), b.astype(jnp.bfloat16),
                               (((a_axis,), (b_axis,)), ((), ())),
                               preferred_element_type=jnp.float32)


def _bf16_matmul_fwd(x, w):
    return bf16_matmul(x, w), (x, w)


def _bf16_matmul_bwd(residuals, g):
    x, w = residuals
    dx = _bf16_dot(g, w, g.ndim - 1, 1)
    dw = jnp.tensordot(x.reshape(-1, x.shape[-1]), g.reshape(-1, g.shape[-1]), axes=(0, 0))
    return dx, dw


bf16_matmul.defvjp(_bf16_matmul_fwd, _bf16_matmul_bwd)


def _bf16_dot_general(lhs, rhs, dimension_numbers, precision=None, preferred_element_type=None):
    """`nn.Dense`'s dot_general hook routed to `bf16_matmul` (Dense only contracts last-with-first)."""
    assert dimension_numbers == (((lhs.ndim - 1,), (0,)), ((), ())), dimension_numbers
    return bf16_matmul(lhs, rhs)


def _dense(width: int, matmul_dtype: str) -> nn.Dense:
    """A Dense layer; float32 parameters either way, only the products change precision."""
    if matmul_dtype == "bfloat16":
        return nn.Dense(width, dot_general=_bf16_dot_general)
    return nn.Dense(width)


def _layer_dtype(index: int, matmul_dtype: str) -> str:
    """The first layer stays float32 whatever `matmul_dtype` says.

    bfloat16 keeps 8 significant bits: raw observations (a joint angle near
    0.9 rad would move in 0.004 rad steps) would be quantised, and the first
    layer is a small share of the work anyway.
    """
    return "float32" if index == 0 else matmul_dtype


class Actor(nn.Module):
    """MLP from observation to the pre-tanh Gaussian's mean and clipped log-std."""

    hidden: tuple[int, ...]
    act_dim: int
    log_std_min: float
    log_std_max: float
    matmul_dtype: str = "float32"

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        x = obs
        for i, width in enumerate(self.hidden):
            x = nn.relu(_dense(width, _layer_dtype(i, self.matmul_dtype))(x))
        mean, log_std = jnp.split(_dense(2 * self.act_dim, self.matmul_dtype)(x), 2, axis=-1)
        return mean, jnp.clip(log_std, self.log_std_min, self.log_std_max)


class BatchRenorm(nn.Module):
    """Batch renormalization (Ioffe 2017) over the leading axis, as CrossQ's critics use it.

    In training (`use_running_average=False`) it normalises by the batch's statistics and
    updates running ones ("batch_stats"); after `warmup_steps` training calls the batch's
    statistics are corrected towards the running ones by r = std_B / std and
    d = (mean_B - mean) / std, clipped to [1/r_max, r_max] and [-d_max, d_max], so that
    training and evaluation (running statistics) see nearly the same normalisation.
    """

    use_running_average: bool
    momentum: float = 0.99
    warmup_steps: int = 100_000
    epsilon: float = 1e-3
    r_max: float = 3.0
    d_max: float = 5.0

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        features = x.shape[-1]
        running_mean = self.variable("batch_stats", "mean", lambda: jnp.zeros(features, jnp.float32))
        running_var = self.variable("batch_stats", "var", lambda: jnp.ones(features, jnp.float32))
        calls = self.variable("batch_stats", "steps", lambda: jnp.zeros((), jnp.int32))
        scale = self.param("scale", nn.initializers.ones, (features,))
        bias = self.param("bias", nn.initializers.zeros, (features,))
        if self.use_running_average:
            mean, var = running_mean.value, running_var.value
        else:
            batch_mean = jnp.mean(x, axis=0)
            batch_var = jnp.var(x, axis=0)
            batch_std = jnp.sqrt(batch_var + self.epsilon)
            running_std = jnp.sqrt(running_var.value + self.epsilon)
            r = jax.lax.stop_gradient(jnp.clip(batch_std / running_std, 1.0 / self.r_max, self.r_max))
            d = jax.lax.stop_gradient(jnp.clip((batch_mean - running_mean.value) / running_std,
                                               -self.d_max, self.d_max))
            # (x - mean_B) / std_B * r + d, written as (x - mean) / sqrt(var + eps)
            renorm_mean = batch_mean - d * batch_std / r
            renorm_var = jnp.square(batch_std / r) - self.epsilon
            warm = calls.value >= self.warmup_steps
            mean = jnp.where(warm, renorm_mean, batch_mean)
            var = jnp.where(warm, renorm_var, batch_var)
            if not self.is_initializing():
                m = self.momentum
                running_mean.value = m * running_mean.value + (1 - m) * jax.lax.stop_gradient(batch_mean)
                running_var.value = m * running_var.value + (1 - m) * jax.lax.stop_gradient(batch_var)
                calls.value = calls.value + 1
        return (x - mean) * jax.lax.rsqrt(var + self.epsilon) * scale + bias


class QNetwork(nn.Module):
    """MLP from (observation, action) to one Q value, optionally LayerNorm after each Dense.

    With `batchrenorm` (CrossQ) the input and each hidden activation are batch-renormalised;
    `train=False` normalises by the running statistics (the actor's loss, evaluation).
    """

    hidden: tuple[int, ...]
    layernorm: bool
    matmul_dtype: str = "float32"
    batchrenorm: bool = False
    train: bool = True
    renorm_momentum: float = 0.99
    renorm_warmup: int = 100_000

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        x = jnp.concatenate([obs, action], axis=-1)
        renorm = partial(BatchRenorm, use_running_average=not self.train, momentum=self.renorm_momentum,
                         warmup_steps=self.renorm_warmup)
        if self.batchrenorm:
            x = renorm()(x)
        for i, width in enumerate(self.hidden):
            x = _dense(width, _layer_dtype(i, self.matmul_dtype))(x)
            if self.layernorm:
                x = nn.LayerNorm()(x)
            x = nn.relu(x)
            if self.batchrenorm:
                x = renorm()(x)
        return _dense(1, self.matmul_dtype)(x)[..., 0]


# Both critics as one module with stacked parameters: one batched matmul per
# layer instead of two small ones. Output shape (2, batch).
TwinQ = nn.vmap(QNetwork, variable_axes={"params": 0, "batch_stats": 0}, split_rngs={"params": True},
                in_axes=None, out_axes=0, axis_size=2)


@struct.dataclass
class SACState:
    """The whole learner as one pytree; `config`, `obs_dim`, `act_dim` are static."""

    actor_params: Any
    # The critics' flax variables: {"params"} and, for CrossQ, {"batch_stats"}; the optimizer
    # sees "params" only.
    critic_params: Any
    target_critic_params: Any   # None for CrossQ (no target networks)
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
    # The actor module (hashable flax dataclass). The default `Actor` is stored
    # with float32 products; `_update` switches it to `config.matmul_dtype`.
    actor: nn.Module = struct.field(pytree_node=False)


class Batch(NamedTuple):
    """Transitions for SAC, leading axes (K, batch) in `update_many`.

    `terminated` is 1.0 only where the episode truly ended (fall, goal);
    time-limit truncations are 0.0 so the target bootstraps through them.
    `bootstrap_steps` is k of an n-step transition (`reward` the discounted sum of k rewards,
    `next_obs` the state k steps on): the target discounts the bootstrap by gamma^k.
    """

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    next_obs: jax.Array
    terminated: jax.Array
    bootstrap_steps: jax.Array


def _default_actor(config: SACConfig, act_dim: int) -> Actor:
    return Actor(config.hidden, act_dim, config.log_std_min, config.log_std_max)


def _actor(state: SACState, matmul_dtype: str = "float32") -> nn.Module:
    """The state's actor module; the default MLP with `matmul_dtype` products."""
    if isinstance(state.actor, Actor) and state.actor.matmul_dtype != matmul_dtype:
        return state.actor.clone(matmul_dtype=matmul_dtype)
    return state.actor


def _apply_actor(actor: nn.Module, params: Any, frozen: Any, obs: jax.Array,
                 **kwargs: Any) -> Any:
    """`actor.apply(params, obs[, frozen])`: the frozen pytree is an argument, never differentiated."""
    if frozen is None:
        return actor.apply(params, obs, **kwargs)
    return actor.apply(params, obs, jax.lax.stop_gradient(frozen), **kwargs)


def _critic(config: SACConfig, train: bool = True) -> nn.Module:
    """The twin critics; `train=False` uses CrossQ's running statistics (other critics ignore it)."""
    return TwinQ(config.critic_widths, config.critic_layernorm, config.matmul_dtype, config.crossq,
                 train, config.batch_renorm_momentum, config.batch_renorm_warmup)


def _optimizers(config: SACConfig) -> tuple[optax.GradientTransformation, ...]:
    """Actor, critic and temperature optimizers.

    The temperature gets plain Adam: weight decay would pull log-alpha towards
    alpha = 1, which is not a regulariser of anything.
    """
    net = optax.adamw(config.lr, b1=config.adam_b1, weight_decay=config.weight_decay)
    return net, net, optax.adam(config.lr, b1=config.adam_b1)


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
                   key: jax.Array) -> tuple[jax.Array, jax.Array]:
    """A reparameterised squashed-Gaussian action and its log-probability.

    `u = mean + std * eps` with `eps = normal(key, mean.shape)`, action `tanh(u)`.
    """
    mean, log_std = _apply_actor(actor, params, frozen, obs)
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
    `config.hidden` still sizes the critics, and `config.matmul_dtype` applies
    to the default actor and the critics only. Create a custom module once and
    reuse it: jit caches (and `load_state` templates) compare it by value.
    """
    if actor is None:
        if frozen is not None:
            raise SkillswitchError("sac.init: `frozen` arrays need an `actor` module that takes them")
        actor = _default_actor(config, act_dim)
    elif not isinstance(actor, nn.Module):
        raise SkillswitchError(f"sac.init: actor must be a flax.linen Module, got {type(actor).__name__}")
    if frozen is not None:
        frozen = jax.tree.map(jnp.asarray, frozen)
    k_actor, k_critic, k_state = jax.random.split(key, 3)
    obs = jnp.zeros((1, obs_dim), jnp.float32)
    action = jnp.zeros((1, act_dim), jnp.float32)
    actor_params = _apply_init(actor, k_actor, obs, frozen)
    mean, log_std = _apply_actor(actor, actor_params, frozen, obs)
    if mean.shape != (1, act_dim) or log_std.shape != (1, act_dim):
        raise SkillswitchError(
            f"sac.init: the actor returns mean {mean.shape} and log_std {log_std.shape} "
            f"for obs (1, {obs_dim}), expected (1, {act_dim}) each")
    critic_params = dict(_critic(config).init(k_critic, obs, action))
    log_alpha = jnp.asarray(math.log(config.init_alpha), jnp.float32)
    actor_tx, critic_tx, alpha_tx = _optimizers(config)
    state = SACState(
        actor_params=actor_params,
        critic_params=critic_params,
        target_critic_params=None if config.crossq else critic_params,
        actor_opt_state=actor_tx.init(actor_params),
        critic_opt_state=critic_tx.init(critic_params["params"]),
        alpha_opt_state=alpha_tx.init(log_alpha),
        log_alpha=log_alpha,
        step=jnp.zeros((), jnp.int32),
        key=k_state,
        frozen=frozen,
        config=config, obs_dim=obs_dim, act_dim=act_dim, actor=actor)
    # Every leaf gets its own buffer: `update_many` donates them, and a buffer
    # shared by two leaves (critic and target here) cannot be donated twice.
    return copy_state(state)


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
    mean, log_std = _apply_actor(_actor(state), state.actor_params, state.frozen, obs)
    if deterministic:
        return jnp.tanh(mean)
    return jnp.tanh(mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape, mean.dtype))


@jax.jit
def actor_distribution(state: SACState, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The actor's pre-tanh Gaussian (mean, log_std) for `obs` (float32 products)."""
    return _apply_actor(_actor(state), state.actor_params, state.frozen, obs)


@jax.jit
def actor_intermediates(state: SACState, obs: jax.Array) -> dict[str, Any]:
    """What the actor `sow`s into "intermediates" for `obs`, as a dict (empty for the default actor).

    Flax sows a tuple per name: the composite's gating weights (n, 5) are
    `actor_intermediates(state, obs)["expert_weights"][0]`.
    """
    _, variables = _apply_actor(_actor(state), state.actor_params, state.frozen, obs,
                                mutable=["intermediates"])
    return dict(variables.get("intermediates", {}))


def _update(state: SACState, batch: Batch) -> tuple[SACState, dict[str, jax.Array]]:
    """One SAC update (critic, actor, temperature, target critics)."""
    config = state.config
    actor, critic = _actor(state, config.matmul_dtype), _critic(config)
    actor_tx, critic_tx, alpha_tx = _optimizers(config)
    key, k_next, k_pi = jax.random.split(state.key, 3)
    alpha = jnp.exp(state.log_alpha)

    # Soft Bellman target, pessimistic over the twins.
    next_action, next_logp = _sample_action(actor, state.actor_params, state.frozen,
                                            batch.next_obs, k_next)
    discount = jnp.power(config.gamma, batch.bootstrap_steps) * (1.0 - batch.terminated)

    def soft_target(next_q):
        return jax.lax.stop_gradient(batch.reward + discount * (jnp.min(next_q, axis=0) - alpha * next_logp))

    if config.crossq:
        # (s, a) and (s', a') in one batch: the batch statistics cover both, which is what lets
        # the critics bootstrap from themselves (no target network).
        n = batch.obs.shape[0]
        both_obs = jnp.concatenate([batch.obs, batch.next_obs])
        both_actions = jnp.concatenate([batch.action, jax.lax.stop_gradient(next_action)])

        def critic_loss_fn(params):
            q_both, stats = critic.apply({**state.critic_params, "params": params}, both_obs, both_actions,
                                         mutable=["batch_stats"])
            q = q_both[:, :n]
            return jnp.sum(jnp.mean(jnp.square(q - soft_target(q_both[:, n:])), axis=-1)), (q, stats)
    else:
        target = soft_target(critic.apply(state.target_critic_params, batch.next_obs, next_action))

        def critic_loss_fn(params):
            q = critic.apply({**state.critic_params, "params": params}, batch.obs, batch.action)
            return jnp.sum(jnp.mean(jnp.square(q - target), axis=-1)), (q, {})

    (critic_loss, (q, stats)), grads = jax.value_and_grad(critic_loss_fn, has_aux=True)(
        state.critic_params["params"])
    updates, critic_opt_state = critic_tx.update(grads, state.critic_opt_state, state.critic_params["params"])
    critic_params = {**state.critic_params, **stats,
                     "params": optax.apply_updates(state.critic_params["params"], updates)}
    evaluate_critic = _critic(config, train=False)

    def actor_loss_fn(params):
        action, logp = _sample_action(actor, params, state.frozen, batch.obs, k_pi)
        q_pi = jnp.min(evaluate_critic.apply(critic_params, batch.obs, action), axis=0)
        return jnp.mean(alpha * logp - q_pi), logp

    def actor_and_temperature_update(_):
        (actor_loss, logp), grads = jax.value_and_grad(actor_loss_fn, has_aux=True)(state.actor_params)
        updates, actor_opt_state = actor_tx.update(grads, state.actor_opt_state, state.actor_params)
        actor_params = optax.apply_updates(state.actor_params, updates)
        # d/d(log alpha) of -log_alpha * mean(logp + target_entropy).
        entropy = -jnp.mean(logp)
        updates, alpha_opt_state = alpha_tx.update(entropy - target_entropy(state), state.alpha_opt_state,
                                                   state.log_alpha)
        log_alpha = optax.apply_updates(state.log_alpha, updates)
        return actor_params, actor_opt_state, log_alpha, alpha_opt_state, actor_loss, entropy

    def unchanged(_):   # NaN metrics: update_many averages the steps that did update
        nan = jnp.full((), jnp.nan, jnp.float32)
        return state.actor_params, state.actor_opt_state, state.log_alpha, state.alpha_opt_state, nan, nan

    if config.policy_delay == 1 and config.actor_start == 0:
        outcome = actor_and_temperature_update(None)
    else:   # the actor's half of the update's arithmetic, on every policy_delay-th step from actor_start on
        due = (state.step % config.policy_delay == 0) & (state.step >= config.actor_start)
        outcome = jax.lax.cond(due, actor_and_temperature_update, unchanged, None)
    actor_params, actor_opt_state, log_alpha, alpha_opt_state, actor_loss, entropy = outcome

    target_critic_params = None if config.crossq else optax.incremental_update(
        critic_params, state.target_critic_params, config.tau)

    new_state = state.replace(
        actor_params=actor_params, critic_params=critic_params,
        target_critic_params=target_critic_params, actor_opt_state=actor_opt_state,
        critic_opt_state=critic_opt_state, alpha_opt_state=alpha_opt_state,
        log_alpha=log_alpha, step=state.step + 1, key=key)
    metrics = {"critic_loss": critic_loss, "actor_loss": actor_loss, "alpha": alpha,
               "entropy": entropy, "mean_q": jnp.mean(q)}
    return new_state, metrics


@partial(jax.jit, donate_argnums=0)
def _update_many(state: SACState, batches: Batch) -> tuple[SACState, dict[str, jax.Array]]:
    state, metrics = jax.lax.scan(_update, state, batches)
    return state, jax.tree.map(jnp.nanmean, metrics)


def update_many(state: SACState, batches: Mapping[str, Any]) -> tuple[SACState, dict[str, jax.Array]]:
    """Run K SAC updates in one jitted call, one per leading-axis slice of `batches`.

    `batches` maps obs (K, B, obs_dim), action (K, B, act_dim), reward (K, B),
    next_obs (K, B, obs_dim), terminated (K, B) and, for n-step transitions,
    bootstrap_steps (K, B) (absent: 1) to float32 arrays; other keys (e.g. reward
    components from the replay buffer) are ignored. Returns the new state and the
    metrics averaged over the K updates. `state` is donated and must not be used
    afterwards.
    """
    batches = {"bootstrap_steps": np.ones_like(batches["reward"]), **batches}
    return _update_many(state, Batch(*(batches[name] for name in Batch._fields)))


def export_actor(state: SACState) -> dict[str, np.ndarray]:
    """The actor as plain numpy arrays, for `skillswitch.policies.gaussian`.

    Keys `w0, b0, ..., wL, bL` (layer L outputs mean and log-std, concatenated)
    plus 0-d `log_std_min` and `log_std_max`. Only for the default `Actor`; a
    custom actor's parameters are `state.actor_params` (for the composite,
    `skillswitch.policies.composite.export_gating(state.actor_params)`).
    """
    if not isinstance(state.actor, Actor):
        raise SkillswitchError(
            f"export_actor exports the default MLP actor, not {type(state.actor).__name__}; "
            "export state.actor_params instead (composite: policies.composite.export_gating)")
    params = state.actor_params["params"]
    weights = {}
    for i in range(len(state.config.hidden) + 1):
        weights[f"w{i}"] = np.asarray(params[f"Dense_{i}"]["kernel"])
        weights[f"b{i}"] = np.asarray(params[f"Dense_{i}"]["bias"])
    weights["log_std_min"] = np.asarray(state.config.log_std_min, np.float32)
    weights["log_std_max"] = np.asarray(state.config.log_std_max, np.float32)
    return weights


def _meta(state: SACState) -> dict[str, Any]:
    meta = {"config": state.config.to_dict(), "obs_dim": state.obs_dim, "act_dim": state.act_dim}
    if not isinstance(state.actor, Actor):  # default-actor headers stay as they were
        meta["actor"] = type(state.actor).__name__
        meta["frozen_leaves"] = len(jax.tree.leaves(state.frozen))
    return meta


def _layout(meta: Mapping[str, Any]) -> dict[str, Any]:
    """The part of a checkpoint header that fixes array shapes.

    The other hyperparameters (lr, gamma, matmul_dtype, ...) may differ on
    resume: the restored state takes the template's.
    """
    config = meta["config"]
    return {"obs_dim": meta["obs_dim"], "act_dim": meta["act_dim"],
            "hidden": list(config["hidden"]),
            "critic_hidden": list(config.get("critic_hidden") or config["hidden"]),
            "critic_layernorm": config["critic_layernorm"], "crossq": config.get("crossq", False),
            "actor": meta.get("actor", "Actor"), "frozen_leaves": meta.get("frozen_leaves", 0)}


def _alike_but_obs(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    """Whether two `_layout`s differ at most in obs_dim."""
    return {**a, "obs_dim": 0} == {**b, "obs_dim": 0}


def save_state(path: str | os.PathLike, state: SACState) -> None:
    """Write the learner to an `.npz` (one array per pytree leaf plus a JSON header), atomically."""
    arrays = {f"leaf_{i:04d}": np.asarray(leaf) for i, leaf in enumerate(jax.tree.leaves(state))}
    arrays["meta"] = np.asarray(json.dumps(_meta(state), sort_keys=True))
    save_npz_atomic(path, arrays)


def load_state(path: str | os.PathLike, template: SACState, narrower_obs: bool = False) -> SACState:
    """Read a learner saved by `save_state`; `template` (e.g. from `init`) gives the structure.

    The result carries the template's config. Raises `SkillswitchError` if the
    file is missing or corrupt, or holds other network sizes than the template;
    with `narrower_obs`, a learner that observes fewer entries than the template
    (and is otherwise alike) is read with its own shapes, for `warm_start`.
    """
    data = load_npz(path)
    leaves, treedef = jax.tree.flatten(template)
    try:
        saved = _layout(json.loads(str(data["meta"])))
    except (KeyError, TypeError, ValueError) as exc:
        raise SkillswitchError(f"{path} is not a SAC learner checkpoint") from exc
    expected = _layout(_meta(template))
    narrower = narrower_obs and saved["obs_dim"] < expected["obs_dim"] and _alike_but_obs(saved, expected)
    if saved != expected and not narrower:
        raise SkillswitchError(
            f"{path} holds another SAC network layout: {saved}, expected {expected}")
    if len(data) != len(leaves) + 1:
        raise SkillswitchError(
            f"{path} holds {len(data) - 1} arrays, expected {len(leaves)}: "
            "not a checkpoint of this SAC learner (another actor layout?)")
    restored = []
    for i, leaf in enumerate(leaves):
        array = data[f"leaf_{i:04d}"]
        if (array.shape != leaf.shape and not narrower) or array.dtype != leaf.dtype:
            raise SkillswitchError(
                f"{path}: array {i} has shape {array.shape} {array.dtype}, "
                f"expected {leaf.shape} {leaf.dtype}")
        restored.append(jnp.array(array))
    state = jax.tree.unflatten(treedef, restored)
    return state.replace(obs_dim=saved["obs_dim"]) if narrower else state


def load_learner(path: str | os.PathLike, like: SACState | None = None) -> SACState:
    """A learner saved by `save_state` with the default MLP actor, rebuilt from its own header;
    or, if `like` has another actor (e.g. the composite, whose modules a header cannot
    rebuild), one of `like`'s layout, or one that observes fewer trailing entries (to
    `warm_start` `like` from)."""
    if like is not None and not isinstance(like.actor, Actor):
        return load_state(path, like, narrower_obs=True)
    data = load_npz(path)
    try:
        meta = json.loads(str(data["meta"]))
        config = SACConfig.from_dict(meta["config"])
        obs_dim, act_dim = int(meta["obs_dim"]), int(meta["act_dim"])
    except (KeyError, TypeError, ValueError) as exc:
        raise SkillswitchError(f"{path} is not a SAC learner checkpoint") from exc
    if "actor" in meta:
        raise SkillswitchError(f"{path} holds a {meta['actor']} actor; only MLP-actor learners can start another run")
    return load_state(path, init(jax.random.PRNGKey(0), obs_dim, act_dim, config))


def warm_start(template: SACState, source: SACState) -> SACState:
    """`template` (a fresh learner) carrying `source`'s actor, critics, target critics and temperature.

    `template` may observe more than `source`: its extra observation entries
    are the trailing ones (e.g. a yaw-rate command appended to a gait's
    observation), and their first-layer weights are zero, so the widened
    networks compute exactly what `source`'s do until training uses the new
    inputs. Optimizer moments start fresh: the run's rewards may differ.  Other
    actors (the composite) need the same layout on both sides but for such trailing
    entries (which the gating network reads last), and keep the template's frozen
    arrays (the experts this run composes).
    """
    template_layout, source_layout = _layout(_meta(template)), _layout(_meta(source))
    alike = _alike_but_obs(template_layout, source_layout)
    if not alike and (not isinstance(template.actor, Actor) or not isinstance(source.actor, Actor)):
        raise SkillswitchError(f"warm start of a {template_layout['actor']} actor needs a learner of "
                               f"the same layout: {template_layout}, got {source_layout}")
    extra = template.obs_dim - source.obs_dim
    if template.config.crossq and extra:
        raise SkillswitchError("a CrossQ learner cannot warm-start from one that observes fewer entries: its "
                               "critics' input statistics have no values for the new ones")
    if extra < 0 or not alike:
        networks = ("hidden", "critic_hidden", "critic_layernorm", "crossq")

        def describe(state, layout):
            return f"obs {state.obs_dim}, act {state.act_dim}, " + ", ".join(f"{k} {layout[k]}" for k in networks)
        raise SkillswitchError(
            f"cannot start from a learner with {describe(source, source_layout)}: this run has "
            f"{describe(template, template_layout)} (only trailing observation entries may be added)")

    def widen(new, old):
        # first-layer kernels read (obs[, action]) on axis -2: the old obs rows, zeros, then the old
        # action rows; a gating network reads fewer obs rows than source.obs_dim, the new ones last
        if new.shape == old.shape:
            return jnp.asarray(old, new.dtype)
        obs_rows = min(old.shape[-2], source.obs_dim)
        rows = jnp.zeros(new.shape, new.dtype)
        rows = rows.at[..., :obs_rows, :].set(old[..., :obs_rows, :])
        return rows.at[..., obs_rows + new.shape[-2] - old.shape[-2]:, :].set(old[..., obs_rows:, :])

    actor_params = jax.tree.map(widen, template.actor_params, source.actor_params)
    critic_params = jax.tree.map(widen, template.critic_params, source.critic_params)
    target_params = jax.tree.map(widen, template.target_critic_params, source.target_critic_params)
    actor_tx, critic_tx, _ = _optimizers(template.config)
    return copy_state(template.replace(
        actor_params=actor_params, critic_params=critic_params, target_critic_params=target_params,
        actor_opt_state=actor_tx.init(actor_params), critic_opt_state=critic_tx.init(critic_params["params"]),
        log_alpha=source.log_alpha))
