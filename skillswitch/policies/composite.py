"""The multi-skill policy: a gating network over frozen experts, composed by MCP.

    w = softmax(gating_mlp(obs[gating inputs]))           2 x 256 ReLU, one weight per expert
    (mu_k, log sigma_k) = expert_k(its own slice of obs)  frozen single-skill actors
    (mu, log sigma) = compose(mu_k, log sigma_k, w)       skillswitch.policies.mcp
    a = tanh(mu + sigma * eps)

Observation slices follow `skillswitch.tasks.goal`.  The numpy functions are
the deployment runtime (numpy only); `CompositeActor` is the same computation
as a flax module whose only parameters are the gating network's, so the SAC
learner trains the gating network while the experts, passed in as a
non-trainable argument, stay frozen (`skillswitch.learn.composite_actor`).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
import numpy as np

from skillswitch.policies.gaussian import mlp_forward, numpy_actor_forward
from skillswitch.policies.mcp import compose
from skillswitch.tasks.goal import EXPERTS, PERIODIC_EXPERTS, expert_blocks, goal_layout
from skillswitch.tasks.layout import STATE_BLOCKS, skill_layout


def gating_blocks(observe_thresholds: bool = False) -> tuple[str, ...]:
    """The goal-task observation blocks the gating network reads, in order: the shared state and
    the goal, then the switch distances if it observes them."""
    return tuple(name for name, _ in STATE_BLOCKS) + ("goal_xy",) + ("switch_distances",) * observe_thresholds


def gating_inputs(turning_experts: tuple[str, ...] = (), previous_action_experts: tuple[str, ...] = (),
                  observe_thresholds: bool = False, speed_commanded_experts: tuple[str, ...] = (),
                  desired_contact_experts: tuple[str, ...] = ()) -> tuple[int, ...]:
    """Goal-task observation indices the gating network reads (`gating_blocks`)."""
    layout = goal_layout(turning_experts, previous_action_experts, observe_thresholds, speed_commanded_experts,
                         desired_contact_experts)
    return layout.indices(gating_blocks(observe_thresholds))


def composition_formula(weighting: str = "product") -> str:
    """The composite's action as multiskill.json and the ONNX export state it."""
    from skillswitch.policies.mcp import FORMULAS

    return ("w = softmax(gating(obs[gating blocks])); (mu_i, log sigma_i) = expert_i(obs[its blocks]) "
            f"[mean | log_std]; {FORMULAS[weighting]}; action = tanh(mu)")


def expert_inputs(turning_experts: tuple[str, ...] = (), previous_action_experts: tuple[str, ...] = (),
                  speed_commanded_experts: tuple[str, ...] = (),
                  desired_contact_experts: tuple[str, ...] = ()) -> tuple[tuple[int, ...], ...]:
    """Goal-task observation indices each expert reads, in EXPERTS order: the blocks of its own
    layout (the state, a periodic expert's clock and if it observes them its pattern's feet down,
    a turning expert's turn command, a speed-commanded expert's speed command, and the previous
    action for an expert that observes it)."""
    layout = goal_layout(turning_experts, previous_action_experts, speed_commanded_experts=speed_commanded_experts,
                         desired_contact_experts=desired_contact_experts)
    return tuple(layout.indices(expert_blocks(name, skill_layout(name in PERIODIC_EXPERTS, name in turning_experts,
                                                                 name in previous_action_experts,
                                                                 name in speed_commanded_experts,
                                                                 name in desired_contact_experts)))
                 for name in EXPERTS)


def softmax(x, xp=np):
    z = xp.exp(x - x.max(axis=-1, keepdims=True))
    return z / z.sum(axis=-1, keepdims=True)


def composite_gaussian(gating: Mapping[str, np.ndarray], experts: Sequence[Mapping[str, np.ndarray]], obs,
                       weighting: str = "product", xp=np, inputs: tuple[tuple[int, ...], ...] | None = None,
                       gating_input: tuple[int, ...] | None = None):
    """(mean, log_std, expert weights) of the composite for goal-task `obs` (..., 31 or more);
    `inputs` are the experts' observation indices (default `expert_inputs()`), `gating_input`
    the gating network's (default `gating_inputs()`)."""
    weights = softmax(mlp_forward(gating, obs[..., np.asarray(gating_input or gating_inputs())], xp), xp)
    return (*compose_experts(experts, obs, weights, weighting, xp, inputs), weights)


def expert_gaussians(experts: Sequence[Mapping[str, np.ndarray]], obs, xp=np,
                     inputs: tuple[tuple[int, ...], ...] | None = None):
    """(means, log_stds), each (E, ..., A): every expert on its slice of goal-task `obs`."""
    means, log_stds = [], []
    for expert, idx in zip(experts, inputs or expert_inputs()):
        mean, log_std = numpy_actor_forward(expert, obs[..., np.asarray(idx)], xp)
        means.append(mean)
        log_stds.append(log_std)
    return xp.stack(means), xp.stack(log_stds)


def packed_expert_gaussians(experts: Sequence[Mapping[str, np.ndarray]], obs, inputs: tuple[tuple[int, ...], ...],
                            xp=np):
    """`expert_gaussians` of (N, obs_dim) `obs` as one (N, 2 * E * A) row per observation (means, then
    log-stds, expert by expert): what the composite's replay buffer keeps so that the learner need
    not run the frozen experts again on every sampled batch (`unpack_expert_gaussians`)."""
    packed = xp.stack(expert_gaussians(experts, obs, xp, inputs))   # (2, E, N, A)
    return xp.moveaxis(packed, 2, 0).reshape(obs.shape[0], -1)


def unpack_expert_gaussians(packed, num_experts: int, xp=np):
    """(means, log_stds), each (E, ..., A), from `packed_expert_gaussians`' rows (..., 2 * E * A)."""
    split = packed.reshape(*packed.shape[:-1], 2, num_experts, -1)
    return xp.moveaxis(split[..., 0, :, :], -2, 0), xp.moveaxis(split[..., 1, :, :], -2, 0)


def compose_experts(experts: Sequence[Mapping[str, np.ndarray]], obs, weights, weighting: str = "product", xp=np,
                    inputs: tuple[tuple[int, ...], ...] | None = None):
    """(mean, log_std) of the experts, each on its slice of goal-task `obs`, composed with `weights` (..., 5)."""
    return compose(*expert_gaussians(experts, obs, xp, inputs), weights, weighting, xp)


def make_composite_actor(hidden: tuple[int, ...] = (256, 256), weighting: str = "product",
                         inputs: tuple[tuple[int, ...], ...] | None = None, gating_input: tuple[int, ...] | None = None):
    """A flax module `actor(obs, experts) -> (mean, log_std)` with the gating network's parameters only."""
    from skillswitch.learn.composite_actor import CompositeActor  # flax only where the learner runs

    return CompositeActor(tuple(hidden), weighting, inputs or expert_inputs(), gating_input or gating_inputs())


def _gating_layers(params) -> list[str]:
    """The gating network's flax layer names, input layer first."""
    return sorted(params["params"], key=lambda name: int(name.split("_")[1]))


def import_gating(params, weights: dict[str, np.ndarray]):
    """`params` (flax gating parameters) holding `weights` (`export_gating`'s form), or None if their
    shapes differ."""
    import jax.numpy as jnp

    layers, tree = _gating_layers(params), params["params"]
    if len(weights) != 2 * len(layers) or any(
            np.shape(weights.get(f"w{i}")) != tree[n]["kernel"].shape for i, n in enumerate(layers)):
        return None
    return {**params, "params": {n: {"kernel": jnp.asarray(weights[f"w{i}"], tree[n]["kernel"].dtype),
                                     "bias": jnp.asarray(weights[f"b{i}"], tree[n]["bias"].dtype)}
                                 for i, n in enumerate(layers)}}


def export_gating(params) -> dict[str, np.ndarray]:
    """Flax gating parameters as numpy `w0, b0, ...` for `composite_gaussian`."""
    layers = _gating_layers(params)
    out = {}
    for i, name in enumerate(layers):
        out[f"w{i}"] = np.asarray(params["params"][name]["kernel"])
        out[f"b{i}"] = np.asarray(params["params"][name]["bias"])
    return out
