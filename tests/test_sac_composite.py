"""The SAC learner training the multi-skill composite actor: only the gating network learns.

Frozen experts ride in the learner state as data (`sac.init(..., actor=, frozen=)`);
these checks pin that they get no gradient, no optimizer state and no weight
decay, that the log-probability SAC uses is the tanh-squashed MCP Gaussian's,
and that save/load and branching carry them along.
"""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from skillswitch.errors import SkillswitchError
from skillswitch.learn import sac, sac_io
from skillswitch.policies.composite import composite_gaussian, expert_inputs, export_gating, make_composite_actor
from skillswitch.policies.gaussian import numpy_actor_forward
from skillswitch.tasks.goal import EXPERTS, GoalTask, goal_config

OBS, ACT, K, B = 31, 12, 4, 16
CONFIG = sac.SACConfig(hidden=(32, 32), batch_size=B, tau=0.3)
# One module instance for every test: jit caches compare the (static) module by value.
ACTOR = make_composite_actor(hidden=(32, 32))


def random_expert(rng, obs_dim, hidden=16, act_dim=ACT):
    return {"w0": rng.normal(0, 0.3, (obs_dim, hidden)).astype(np.float32),
            "b0": rng.normal(0, 0.1, hidden).astype(np.float32),
            "w1": rng.normal(0, 0.3, (hidden, 2 * act_dim)).astype(np.float32),
            "b1": rng.normal(0, 0.1, 2 * act_dim).astype(np.float32),
            "log_std_min": np.float32(-5), "log_std_max": np.float32(2)}


def random_experts(seed=0):
    rng = np.random.default_rng(seed)
    return tuple(random_expert(rng, len(idx)) for idx in expert_inputs())


def goal_obs(n=6, seed=0):
    return GoalTask(goal_config(), num=n, seed=seed).reset().astype(np.float32)


def random_batches(seed=0, k=K):
    rng = np.random.default_rng(seed)
    obs = goal_obs(8, seed)
    pick = lambda: obs[rng.integers(0, len(obs), (k, B))] + rng.normal(0, 0.05, (k, B, OBS)).astype(np.float32)
    return {"obs": pick(), "action": rng.uniform(-1, 1, (k, B, ACT)).astype(np.float32),
            "reward": rng.normal(size=(k, B)).astype(np.float32), "next_obs": pick(),
            "terminated": (rng.uniform(size=(k, B)) < 0.1).astype(np.float32)}


def composite_state(seed=0, experts_seed=0):
    return sac.init(jax.random.PRNGKey(seed), OBS, ACT, CONFIG, actor=ACTOR, frozen=random_experts(experts_seed))


def leaves(tree):
    return [np.array(x) for x in jax.tree.leaves(tree)]


def assert_trees_equal(a, b):
    assert jax.tree.structure(a) == jax.tree.structure(b)
    for x, y in zip(leaves(a), leaves(b)):
        assert x.dtype == y.dtype
        np.testing.assert_array_equal(x, y)


def test_updates_train_the_gating_only_and_leave_the_experts_bit_identical():
    experts = random_experts()
    state = sac.init(jax.random.PRNGKey(0), OBS, ACT, CONFIG, actor=ACTOR, frozen=experts)
    gating_before = leaves(state.actor_params)
    assert set(state.actor_params["params"]) == {"Dense_0", "Dense_1", "Dense_2"}
    for seed in range(3):
        state, metrics = sac.update_many(state, random_batches(seed))
    assert int(state.step) == 3 * K and all(np.isfinite(float(v)) for v in metrics.values())
    assert all(not np.array_equal(a, b) for a, b in zip(gating_before, leaves(state.actor_params)))
    assert_trees_equal(state.frozen, jax.tree.map(jnp.asarray, experts))  # no gradient, no weight decay
    # Optimizer state: the actor's mirrors the gating parameters only; nothing is expert-shaped.
    expert_shapes = {x.shape for x in leaves(experts) if x.ndim}
    opt_shapes = [x.shape for x in leaves((state.actor_opt_state, state.critic_opt_state, state.alpha_opt_state))]
    assert not expert_shapes & set(opt_shapes), expert_shapes & set(opt_shapes)
    adam = state.actor_opt_state[0]
    assert jax.tree.structure(adam.mu) == jax.tree.structure(state.actor_params)
    assert sum(x.size for x in leaves(state.actor_opt_state)) == 2 * sum(x.size for x in gating_before) + 1
    # The experts are jit data, not baked-in constants: new values, same compiled update, new result.
    compiled = sac._update_many._cache_size()
    other = sac.copy_state(state).replace(frozen=jax.tree.map(jnp.asarray, random_experts(1)))
    _, m_other = sac.update_many(other, random_batches(7))
    _, m_same = sac.update_many(state, random_batches(7))
    assert sac._update_many._cache_size() == compiled
    assert float(m_other["actor_loss"]) != float(m_same["actor_loss"])


def test_updates_on_the_experts_outputs_kept_per_transition_equal_updates_that_run_the_experts():
    """The replay buffer keeps each transition's experts' Gaussians (`packed_expert_gaussians`); an
    update given them must be the update that runs the experts itself, with fewer FLOPs."""
    from skillswitch.bench.learner import update_flops
    from skillswitch.policies.composite import packed_expert_gaussians

    experts, batches = random_experts(), random_batches(3)
    pack = lambda obs: packed_expert_gaussians(experts, obs.reshape(-1, OBS), expert_inputs()).reshape(K, B, -1)
    kept = {**batches, "actor_inputs": pack(batches["obs"]), "next_actor_inputs": pack(batches["next_obs"])}
    assert kept["actor_inputs"].shape == (K, B, 2 * len(EXPERTS) * ACT)
    state = composite_state()
    flops_recomputed, flops_kept = update_flops(state, batches), update_flops(state, kept)
    ran, ran_metrics = sac.update_many(sac.copy_state(state), batches)
    took, took_metrics = sac.update_many(sac.copy_state(state), kept)
    for name in ran_metrics:
        np.testing.assert_allclose(float(took_metrics[name]), float(ran_metrics[name]), rtol=1e-5, err_msg=name)
    for x, y in zip(leaves(took.actor_params), leaves(ran.actor_params)):
        np.testing.assert_allclose(x, y, rtol=1e-4, atol=1e-6)
    assert flops_kept < 0.9 * flops_recomputed   # even these 16-wide experts cost a tenth of the update


def numeric_log_density(u, obs, gating, experts):
    """log p(tanh(u)) in float64 without MCP's closed form nor the tanh identity.

    Per action dimension, the pre-tanh density is the normalised weighted product
    prod_k N(u; mu_k, sigma_k)^{w_k} (normaliser by quadrature), and the squash
    is the change of variables a = tanh(u) with a finite-difference Jacobian.
    """
    _, _, w = composite_gaussian(gating, experts, obs)
    w = np.asarray(w, np.float64)
    mus, sigmas = [], []
    for expert, idx in zip(experts, expert_inputs()):
        mu, log_std = numpy_actor_forward(expert, obs[np.asarray(idx)])
        mus.append(np.asarray(mu, np.float64))
        sigmas.append(np.exp(np.asarray(log_std, np.float64)))
    mus, sigmas = np.stack(mus), np.stack(sigmas)  # (5, A)

    def log_product(x, d):  # x (..., ) for action dimension d
        x = np.asarray(x)[..., None]
        logn = -0.5 * ((x - mus[:, d]) / sigmas[:, d]) ** 2 - np.log(sigmas[:, d]) - 0.5 * np.log(2 * np.pi)
        return (w * logn).sum(-1)

    total = 0.0
    for d in range(len(u)):
        lo, hi = mus[:, d].min() - 12 * sigmas[:, d].max(), mus[:, d].max() + 12 * sigmas[:, d].max()
        grid = np.linspace(lo, hi, 200_001)
        log_z = np.log(np.trapezoid(np.exp(log_product(grid, d)), grid))
        h = 1e-6
        jacobian = (np.tanh(u[d] + h) - np.tanh(u[d] - h)) / (2 * h)
        total += log_product(u[d], d) - log_z - np.log(jacobian)
    return total


def test_log_prob_is_the_squashed_composite_gaussian_and_matches_numpy():
    state = composite_state(seed=1)
    state, _ = sac.update_many(state, random_batches(3))
    obs = goal_obs(5, seed=2)
    gating = export_gating(state.actor_params)
    experts = [{k: np.asarray(v) for k, v in e.items()} for e in state.frozen]
    # (mean, log_std) of the JAX composite equal the numpy runtime's; so do the logged weights.
    mean, log_std = sac.actor_distribution(state, obs)
    np_mean, np_log_std, np_weights = composite_gaussian(gating, experts, obs)
    np.testing.assert_allclose(np.asarray(mean), np_mean, atol=1e-5)
    np.testing.assert_allclose(np.asarray(log_std), np_log_std, atol=1e-5)
    weights = sac.actor_intermediates(state, obs)["expert_weights"][0]
    assert weights.shape == (5, len(EXPERTS))
    np.testing.assert_allclose(np.asarray(weights), np_weights, atol=1e-6)
    np.testing.assert_allclose(np.asarray(sac.act(state, obs, None, deterministic=True)), np.tanh(np_mean), atol=1e-5)
    # The sample and log-probability the SAC losses use (the same helper `_update` calls).
    key = jax.random.PRNGKey(4)
    action, logp = sac._sample_action(state.actor, state.actor_params, state.frozen, jnp.asarray(obs), key)
    u = np.asarray(mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape))
    np.testing.assert_allclose(np.asarray(action), np.tanh(u), atol=1e-6)
    np.testing.assert_allclose(np.asarray(logp), np.asarray(sac.squashed_gaussian_log_prob(u, mean, log_std)),
                               rtol=1e-6, atol=1e-5)
    for i in range(2):  # the log-density from first principles
        expected = numeric_log_density(u[i].astype(np.float64), obs[i], gating, experts)
        np.testing.assert_allclose(float(logp[i]), expected, rtol=1e-5, atol=1e-4)


def test_save_load_roundtrip_restores_experts_and_gating(tmp_path):
    state = composite_state(seed=0)
    state, _ = sac.update_many(state, random_batches(1))
    sac_io.save_state(tmp_path / "learner.npz", state)
    template = composite_state(seed=9, experts_seed=5)  # other gating, other experts, same shapes
    loaded = sac_io.load_state(tmp_path / "learner.npz", template)
    assert_trees_equal(loaded.frozen, state.frozen)
    assert_trees_equal(loaded.actor_params, state.actor_params)
    assert_trees_equal(loaded, state)
    assert loaded.actor == state.actor and int(loaded.step) == K
    _, m1 = sac.update_many(state, random_batches(2))
    _, m2 = sac.update_many(loaded, random_batches(2))
    assert {k: float(v) for k, v in m1.items()} == {k: float(v) for k, v in m2.items()}
    # A composite checkpoint is not a default-actor learner, nor the other way round.
    default = sac.init(jax.random.PRNGKey(0), OBS, ACT, CONFIG)
    with pytest.raises(SkillswitchError, match="layout"):
        sac_io.load_state(tmp_path / "learner.npz", default)
    sac_io.save_state(tmp_path / "default.npz", default)
    with pytest.raises(SkillswitchError, match="layout"):
        sac_io.load_state(tmp_path / "default.npz", composite_state())
    with pytest.raises(SkillswitchError, match="export_gating"):
        sac_io.export_actor(loaded)


def test_a_composite_run_starts_from_another_runs_gating_and_keeps_its_own_experts(tmp_path):
    trained = composite_state(seed=0)
    trained, _ = sac.update_many(trained, random_batches(1))
    sac_io.save_state(tmp_path / "learner.npz", trained)
    fresh = composite_state(seed=9, experts_seed=5)   # this run composes other experts
    warm = sac_io.warm_start(fresh, sac_io.load_learner(tmp_path / "learner.npz", like=fresh))
    for part in ("actor_params", "critic_params", "target_critic_params"):
        assert_trees_equal(getattr(warm, part), getattr(trained, part))
    assert float(warm.log_alpha) == float(trained.log_alpha)
    assert_trees_equal(warm.frozen, fresh.frozen)
    assert_trees_equal(warm.actor_opt_state, fresh.actor_opt_state)   # fresh optimizer moments
    with pytest.raises(SkillswitchError, match="same layout"):
        sac_io.warm_start(fresh, sac.init(jax.random.PRNGKey(0), OBS, ACT, CONFIG))


def test_copy_state_branches_are_independent_under_donation():
    state = composite_state(seed=2)
    before = leaves(state)
    branch = sac.copy_state(state)
    state, _ = sac.update_many(state, random_batches(4))  # donates the original buffers
    assert all(np.array_equal(a, b) for a, b in zip(before, leaves(branch)))
    branch, _ = sac.update_many(branch, random_batches(5))
    assert int(branch.step) == int(state.step) == K
    assert not np.array_equal(leaves(branch.actor_params)[0], leaves(state.actor_params)[0])
    assert_trees_equal(branch.frozen, state.frozen)
    assert_trees_equal(state.frozen, jax.tree.map(jnp.asarray, random_experts(0)))
