"""The composite multi-skill policy: slices, numpy vs JAX, frozen experts."""
import jax
import jax.numpy as jnp
import numpy as np

from skillswitch.policies.composite import composite_gaussian, expert_inputs, export_gating, make_composite_actor
from skillswitch.tasks.goal import EXPERTS, GoalTask, goal_config


def random_expert(rng, obs_dim, hidden=16, act_dim=12):
    return {"w0": rng.normal(0, 0.3, (obs_dim, hidden)).astype(np.float32), "b0": np.zeros(hidden, np.float32),
            "w1": rng.normal(0, 0.3, (hidden, 2 * act_dim)).astype(np.float32), "b1": np.zeros(2 * act_dim, np.float32),
            "log_std_min": np.float32(-5), "log_std_max": np.float32(2)}


def test_each_expert_reads_the_shared_state_and_its_own_clock():
    inputs = dict(zip(EXPERTS, expert_inputs()))
    assert inputs["recovery"] == tuple(range(21))
    assert inputs["trot"][-2:] == (23, 24) and inputs["gallop"][-2:] == (29, 30)
    assert all(len(inputs[k]) == 23 for k in EXPERTS[1:])


def test_jax_actor_matches_numpy_runtime_and_trains_only_the_gating():
    rng = np.random.default_rng(0)
    experts = [random_expert(rng, len(idx)) for idx in expert_inputs()]
    task = GoalTask(goal_config(), num=6, seed=0)
    obs = task.reset()
    actor = make_composite_actor(hidden=(32, 32))
    jexperts = jax.tree.map(jnp.asarray, experts)
    params = actor.init(jax.random.PRNGKey(0), jnp.asarray(obs), jexperts)
    assert set(params["params"]) == {"Dense_0", "Dense_1", "Dense_2"}  # the gating network only
    mean, log_std = actor.apply(params, jnp.asarray(obs), jexperts)
    np_mean, np_log_std, weights = composite_gaussian(export_gating(params), experts, obs)
    np.testing.assert_allclose(mean, np_mean, atol=1e-5)
    np.testing.assert_allclose(log_std, np_log_std, atol=1e-5)
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, rtol=1e-6)
    # gradients reach the gating parameters; the experts are an argument, not parameters
    grads = jax.grad(lambda p: actor.apply(p, jnp.asarray(obs), jexperts)[0].sum())(params)
    assert all(float(jnp.abs(g).sum()) > 0 for g in jax.tree.leaves(grads))


def test_actors_with_equal_settings_are_equal_modules():
    assert make_composite_actor((32, 32)) == make_composite_actor((32, 32))
    assert make_composite_actor((32, 32)) != make_composite_actor((32, 32), weighting="paper")


def test_new_metadata_names_the_activation_output_layout_and_gating_blocks():
    from skillswitch.policies.composite import composition_formula, gating_blocks, gating_inputs
    from skillswitch.tasks import task_config
    from skillswitch.tasks.goal import goal_layout
    from skillswitch.tasks.skills import SkillTask, policy_metadata

    meta = policy_metadata(SkillTask(task_config("trot")))
    assert meta["activation"] == "relu" and meta["output_layout"] == [["mean", 12], ["log_std", 12]]
    for observe in (False, True):
        layout = goal_layout(observe_thresholds=observe)
        assert layout.indices(gating_blocks(observe)) == gating_inputs(observe_thresholds=observe)
    assert "sigma_i^2" in composition_formula("product") and "tanh" in composition_formula("paper")
