"""A SAC learner's files: `save_state`/`load_state` (the whole pytree as an `.npz`),
`load_learner` (rebuilt from the file's own header), `warm_start` (a fresh learner carrying
another's networks) and `export_actor` (the actor as plain numpy arrays).

Every trainer writes and reads its learner through these (the run directory's checkpoint
rotation is `learn.run_checkpoints`).
"""
from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from skillswitch.errors import SkillswitchError
from skillswitch.learn.sac import Actor, SACState, copy_state, init, optimizers
from skillswitch.learn.sac_config import SACConfig
from skillswitch.npzio import load_npz, save_npz_atomic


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


def _header(state: SACState) -> dict[str, Any]:
    header = {"config": state.config.to_dict(), "obs_dim": state.obs_dim, "act_dim": state.act_dim}
    if not isinstance(state.actor, Actor):  # default-actor headers stay as they were
        header["actor"] = type(state.actor).__name__
        header["frozen_leaves"] = len(jax.tree.leaves(state.frozen))
    return header


def _layout(header: Mapping[str, Any]) -> dict[str, Any]:
    """The part of a checkpoint header that fixes array shapes.

    The other hyperparameters (lr, gamma, ...) may differ on resume: the restored
    state takes the template's.
    """
    config = header["config"]
    return {"obs_dim": header["obs_dim"], "act_dim": header["act_dim"], "hidden": list(config["hidden"]),
            "critic_layernorm": config["critic_layernorm"], "actor": header.get("actor", "Actor"),
            "frozen_leaves": header.get("frozen_leaves", 0)}


def _alike_but_obs(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    """Whether two `_layout`s differ at most in obs_dim."""
    return {**a, "obs_dim": 0} == {**b, "obs_dim": 0}


def save_state(path: str | os.PathLike, state: SACState) -> None:
    """Write the learner to an `.npz` (one array per pytree leaf plus a JSON header), atomically."""
    arrays = {f"leaf_{i:04d}": np.asarray(leaf) for i, leaf in enumerate(jax.tree.leaves(state))}
    arrays["meta"] = np.asarray(json.dumps(_header(state), sort_keys=True))
    save_npz_atomic(path, arrays)


def _saved_header(path: str | os.PathLike, data: Mapping[str, np.ndarray]) -> dict[str, Any]:
    try:
        header = json.loads(str(data["meta"]))
        _layout(header)
    except (KeyError, TypeError, ValueError) as exc:
        raise SkillswitchError(f"{path} is not a SAC learner checkpoint") from exc
    return header


def load_state(path: str | os.PathLike, template: SACState, narrower_obs: bool = False) -> SACState:
    """Read a learner saved by `save_state`; `template` (e.g. from `init`) gives the structure.

    The result carries the template's config. Raises `SkillswitchError` if the
    file is missing or corrupt, or holds other network sizes than the template;
    with `narrower_obs`, a learner that observes fewer entries than the template
    (and is otherwise alike) is read with its own shapes, for `warm_start`.
    """
    data = load_npz(path)
    leaves, treedef = jax.tree.flatten(template)
    saved, expected = _layout(_saved_header(path, data)), _layout(_header(template))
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
    header = _saved_header(path, load_npz(path))
    if "actor" in header:
        raise SkillswitchError(f"{path} holds a {header['actor']} actor; only MLP-actor learners can start another run")
    config = SACConfig.from_dict(header["config"])
    return load_state(path, init(jax.random.PRNGKey(0), int(header["obs_dim"]), int(header["act_dim"]), config))


def _widen(new: jax.Array, old: jax.Array, source_obs_dim: int) -> jax.Array:
    """`old` in `new`'s shape: a first-layer kernel reads (obs[, action]) on axis -2, so the old obs
    rows come first, then zero rows for the observation entries added, then the old action rows;
    a gating network reads fewer obs rows than the source observes, the added ones last."""
    if new.shape == old.shape:
        return jnp.asarray(old, new.dtype)
    obs_rows = min(old.shape[-2], source_obs_dim)
    rows = jnp.zeros(new.shape, new.dtype)
    rows = rows.at[..., :obs_rows, :].set(old[..., :obs_rows, :])
    return rows.at[..., obs_rows + new.shape[-2] - old.shape[-2]:, :].set(old[..., obs_rows:, :])


def _check_warm_start(template: SACState, source: SACState) -> None:
    template_layout, source_layout = _layout(_header(template)), _layout(_header(source))
    alike = _alike_but_obs(template_layout, source_layout)
    if not alike and (not isinstance(template.actor, Actor) or not isinstance(source.actor, Actor)):
        raise SkillswitchError(f"warm start of a {template_layout['actor']} actor needs a learner of "
                               f"the same layout: {template_layout}, got {source_layout}")
    if template.obs_dim < source.obs_dim or not alike:
        def describe(state, layout):
            return (f"obs {state.obs_dim}, act {state.act_dim}, "
                    + ", ".join(f"{k} {layout[k]}" for k in ("hidden", "critic_layernorm")))
        raise SkillswitchError(
            f"cannot start from a learner with {describe(source, source_layout)}: this run has "
            f"{describe(template, template_layout)} (only trailing observation entries may be added)")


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
    _check_warm_start(template, source)

    def widen(new, old):
        return _widen(new, old, source.obs_dim)

    actor_params = jax.tree.map(widen, template.actor_params, source.actor_params)
    critic_params = jax.tree.map(widen, template.critic_params, source.critic_params)
    target_params = jax.tree.map(widen, template.target_critic_params, source.target_critic_params)
    actor_tx, critic_tx, _ = optimizers(template.config)
    return copy_state(template.replace(
        actor_params=actor_params, critic_params=critic_params, target_critic_params=target_params,
        actor_opt_state=actor_tx.init(actor_params), critic_opt_state=critic_tx.init(critic_params["params"]),
        log_alpha=source.log_alpha))
