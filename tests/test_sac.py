"""SAC learner, replay buffer and numpy actor: unit checks, then Pendulum-v1 must be solved."""
import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from skillswitch.errors import SkillswitchError
from skillswitch.learn import sac, sac_io
from skillswitch.learn.replay import ReplayBuffer, named_components
from skillswitch.policies.gaussian import numpy_actor_forward

OBS, ACT, K, B = 5, 3, 4, 16
# One small config (and K of 4 or 1) for all unit tests, so they share compiled updates.
SMALL = sac.SACConfig(hidden=(32, 32), batch_size=B, tau=0.3)


def random_batches(seed=0, k=K, terminated=0.0):
    rng = np.random.default_rng(seed)
    return {"obs": rng.normal(size=(k, B, OBS)).astype(np.float32),
            "action": rng.uniform(-1, 1, (k, B, ACT)).astype(np.float32),
            "reward": rng.normal(size=(k, B)).astype(np.float32),
            "next_obs": rng.normal(size=(k, B, OBS)).astype(np.float32),
            "terminated": np.full((k, B), terminated, np.float32)}


def leaves(state):
    return [np.array(x) for x in jax.tree.leaves(state)]


def test_soft_update_moves_targets_tau_of_the_way():
    state = sac.init(jax.random.PRNGKey(0), OBS, ACT, SMALL)
    # Make the target differ from the critic first, so the check is not trivial.
    state, _ = sac.update_many(state, random_batches())
    old_target = leaves(state.target_critic_params)
    state, _ = sac.update_many(state, random_batches(seed=1, k=1))
    for new, old, critic in zip(leaves(state.target_critic_params), old_target,
                                leaves(state.critic_params)):
        np.testing.assert_allclose(new, 0.3 * critic + 0.7 * old, rtol=1e-5, atol=1e-6)
    assert not np.allclose(old_target[0], leaves(state.critic_params)[0])


def test_policy_delay_updates_actor_and_temperature_on_every_nth_step_and_the_critics_on_each():
    state = sac.init(jax.random.PRNGKey(0), OBS, ACT, sac.SACConfig(hidden=(32, 32), batch_size=B, policy_delay=2))
    changed = []
    for seed in range(3):   # update steps 0, 1, 2
        before = sac.copy_state(state)
        state, metrics = sac.update_many(state, random_batches(seed, k=1))
        actor_moved = not np.allclose(leaves(before.actor_params)[0], leaves(state.actor_params)[0])
        changed.append((actor_moved, float(before.log_alpha) != float(state.log_alpha),
                        np.isfinite(float(metrics["actor_loss"]))))
        assert not np.allclose(leaves(before.critic_params)[0], leaves(state.critic_params)[0])
    assert changed == [(True, True, True), (False, False, False), (True, True, True)]
    _, metrics = sac.update_many(state, random_batches(4, k=4))   # averages the two actor steps of four
    assert np.isfinite(float(metrics["actor_loss"])) and np.isfinite(float(metrics["entropy"]))


def test_squashed_log_prob_matches_change_of_variables_numerically():
    mean, log_std = 0.4, np.log(0.9)
    # Finite-difference |d tanh/du| in float64, down to where it is 1e-7.
    u = np.linspace(-8.0, 8.0, 401)
    h = 1e-5
    jacobian = (np.tanh(u + h) - np.tanh(u - h)) / (2 * h)
    gaussian = -0.5 * ((u - mean) / np.exp(log_std)) ** 2 - log_std - 0.5 * np.log(2 * np.pi)
    expected = gaussian - np.log(jacobian)
    got = sac.squashed_gaussian_log_prob(jnp.asarray(u[:, None], jnp.float32),
                                         jnp.float32(mean), jnp.float32(log_std))
    np.testing.assert_allclose(np.asarray(got), expected, rtol=1e-4, atol=2e-3)
    # And it is a density over actions: it integrates to 1 on (-1, 1).
    a = np.linspace(-1 + 1e-7, 1 - 1e-7, 400_001)
    density = np.exp(np.asarray(sac.squashed_gaussian_log_prob(
        jnp.asarray(np.arctanh(a)[:, None], jnp.float32), jnp.float32(mean), jnp.float32(log_std))))
    assert abs(np.trapezoid(density, a) - 1.0) < 1e-3
    # Independent dimensions add.
    two = sac.squashed_gaussian_log_prob(jnp.array([[0.3, -1.2]]), jnp.array([0.1, 0.2]), jnp.array([0.0, -0.5]))
    one = [sac.squashed_gaussian_log_prob(jnp.array([[x]]), jnp.array([m]), jnp.array([s]))
           for x, m, s in [(0.3, 0.1, 0.0), (-1.2, 0.2, -0.5)]]
    np.testing.assert_allclose(np.asarray(two), np.asarray(one[0] + one[1]), rtol=1e-6)


def soft_target(state, batch):
    """The soft Bellman target written out independently of `sac._update`.

    r + gamma (1 - terminated) (min_i Q'_i(s', a') - alpha log pi(a'|s')), with
    a' drawn with the key `_update` uses for it (second of three splits).
    """
    config = state.config
    _, k_next, _ = jax.random.split(state.key, 3)
    mean, log_std = sac.Actor(config.hidden, ACT, config.log_std_min, config.log_std_max).apply(
        state.actor_params, batch["next_obs"])
    u = mean + jnp.exp(log_std) * jax.random.normal(k_next, mean.shape)
    gaussian = jax.scipy.stats.norm.logpdf(u, mean, jnp.exp(log_std))
    logp = jnp.sum(gaussian - jnp.log1p(-jnp.tanh(u) ** 2), axis=-1)
    next_q = sac.TwinQ(config.hidden, config.critic_layernorm).apply(
        state.target_critic_params, batch["next_obs"], jnp.tanh(u))
    soft_value = jnp.minimum(next_q[0], next_q[1]) - jnp.exp(state.log_alpha) * logp
    return batch["reward"] + config.gamma * (1.0 - batch["terminated"]) * soft_value


@pytest.mark.parametrize("terminated", [0.0, 1.0])
def test_critic_loss_is_against_the_soft_bellman_target(terminated):
    """Terminated transitions do not bootstrap; the others (truncations too) do, through the min of the twins."""
    state = sac.init(jax.random.PRNGKey(3), OBS, ACT, SMALL)
    batches = random_batches(seed=4, k=1, terminated=terminated)
    batch = {name: value[0] for name, value in batches.items()}
    target = soft_target(state, batch)
    if terminated:
        np.testing.assert_array_equal(np.asarray(target), batch["reward"])
    q = sac.TwinQ(SMALL.hidden, SMALL.critic_layernorm).apply(state.critic_params, batch["obs"], batch["action"])
    expected = float(jnp.sum(jnp.mean((q - target) ** 2, axis=-1)))
    _, metrics = sac.update_many(state, batches)
    np.testing.assert_allclose(float(metrics["critic_loss"]), expected, rtol=1e-4)


def test_save_load_roundtrip_restores_everything(tmp_path):
    state = sac.init(jax.random.PRNGKey(0), OBS, ACT, SMALL)
    state, _ = sac.update_many(state, random_batches())
    sac_io.save_state(tmp_path / "learner.npz", state)
    loaded = sac_io.load_state(tmp_path / "learner.npz", sac.init(jax.random.PRNGKey(9), OBS, ACT, SMALL))
    for a, b in zip(leaves(state), leaves(loaded)):
        np.testing.assert_array_equal(a, b)
    assert int(loaded.step) == K
    # Both continue identically (same PRNG key, same parameters, same optimizer moments).
    _, m1 = sac.update_many(state, random_batches(seed=1))
    _, m2 = sac.update_many(loaded, random_batches(seed=1))
    assert {k: float(v) for k, v in m1.items()} == {k: float(v) for k, v in m2.items()}


def test_load_errors_are_one_line_skillswitch_errors(tmp_path):
    template = sac.init(jax.random.PRNGKey(0), OBS, ACT, SMALL)
    with pytest.raises(SkillswitchError, match="not found"):
        sac_io.load_state(tmp_path / "missing.npz", template)
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    with pytest.raises(SkillswitchError, match="corrupt"):
        sac_io.load_state(tmp_path / "junk.npz", template)
    sac_io.save_state(tmp_path / "ok.npz", template)
    (tmp_path / "torn.npz").write_bytes((tmp_path / "ok.npz").read_bytes()[:5000])
    with pytest.raises(SkillswitchError):
        sac_io.load_state(tmp_path / "torn.npz", template)
    bigger = sac.init(jax.random.PRNGKey(0), OBS, ACT, sac.SACConfig(hidden=(64, 64)))
    with pytest.raises(SkillswitchError, match="layout"):
        sac_io.load_state(tmp_path / "ok.npz", bigger)
    # Hyperparameters that do not change shapes may differ: the template's win.
    resumed = sac_io.load_state(tmp_path / "ok.npz", sac.init(jax.random.PRNGKey(1), OBS, ACT,
                                                           sac.SACConfig(hidden=(32, 32), lr=1e-3)))
    assert resumed.config.lr == 1e-3
    assert not list(tmp_path.glob(".*tmp")), "atomic writes leave no temporary files"


def test_copy_is_independent_of_the_donated_original():
    state = sac.init(jax.random.PRNGKey(0), OBS, ACT, SMALL)
    before = leaves(state)
    branch = sac.copy_state(state)
    state, _ = sac.update_many(state, random_batches())  # donates the original buffers
    for a, b in zip(before, leaves(branch)):
        np.testing.assert_array_equal(a, b)
    branch, _ = sac.update_many(branch, random_batches(seed=5))
    assert int(branch.step) == int(state.step) == K
    assert not np.array_equal(leaves(branch.actor_params)[0], leaves(state.actor_params)[0])


def test_numpy_actor_equals_jax_actor():
    state = sac.init(jax.random.PRNGKey(2), OBS, ACT, SMALL)
    state, _ = sac.update_many(state, random_batches())
    obs = np.random.default_rng(0).normal(size=(7, OBS)).astype(np.float32) * 3
    weights = sac_io.export_actor(state)
    assert all(isinstance(v, np.ndarray) for v in weights.values())
    mean, log_std = numpy_actor_forward(weights, obs)
    jax_mean, jax_log_std = sac.Actor(SMALL.hidden, ACT, SMALL.log_std_min, SMALL.log_std_max).apply(
        state.actor_params, obs)
    np.testing.assert_allclose(mean, np.asarray(jax_mean), atol=1e-5)
    np.testing.assert_allclose(log_std, np.asarray(jax_log_std), atol=1e-5)
    np.testing.assert_allclose(np.tanh(mean), np.asarray(sac.act(state, obs, None, deterministic=True)),
                               atol=1e-5)
    one_mean, _ = numpy_actor_forward(weights, obs[0])
    np.testing.assert_allclose(one_mean, mean[0], atol=1e-6)


def test_replay_wraps_around_and_samples_stacked_batches(tmp_path):
    buffer = ReplayBuffer(5, 2, 1, component_names=["a", "b"], extra_names=["goal_distance"])

    def add(start, n):
        i = np.arange(start, start + n, dtype=np.float32)
        buffer.add_batch(np.stack([i, i], 1), i[:, None], i, np.stack([i, i], 1) + 1, i % 2,
                         reward_components={"a": i, "b": -i}, goal_distance=10 * i)

    add(0, 3)
    assert len(buffer) == 3
    add(3, 4)  # wraps: keeps transitions 2..6
    assert len(buffer) == 5
    state = buffer.state_dict()
    np.testing.assert_array_equal(state["reward"], [2, 3, 4, 5, 6])
    np.testing.assert_array_equal(state["goal_distance"], [20, 30, 40, 50, 60])
    np.testing.assert_array_equal(state["reward_components"][:, 1], [-2, -3, -4, -5, -6])

    batch = buffer.sample(np.random.default_rng(0), batch_size=8, n_batches=3)
    assert batch["obs"].shape == (3, 8, 2) and batch["action"].shape == (3, 8, 1)
    assert batch["reward"].shape == (3, 8) and batch["reward_components"].shape == (3, 8, 2)
    assert batch["goal_distance"].shape == (3, 8) and batch["obs"].dtype == np.float32
    named = named_components(batch["reward_components"], buffer.component_names)
    np.testing.assert_array_equal(named["b"], -batch["reward"])
    assert set(np.unique(batch["reward"])) <= {2, 3, 4, 5, 6}
    np.testing.assert_array_equal(batch["next_obs"][..., 0], batch["reward"] + 1)
    np.testing.assert_array_equal(batch["terminated"], batch["reward"] % 2)
    same = buffer.sample(np.random.default_rng(0), batch_size=8, n_batches=3)
    np.testing.assert_array_equal(same["reward"], batch["reward"])

    # Checkpoint through np.savez into a larger buffer; it continues where it was.
    np.savez(tmp_path / "replay.npz", **state)
    with np.load(tmp_path / "replay.npz") as data:
        restored = ReplayBuffer(8, 2, 1, component_names=["a", "b"], extra_names=["goal_distance"])
        restored.load_state_dict(dict(data))
    assert len(restored) == 5
    np.testing.assert_array_equal(restored.state_dict()["reward"], [2, 3, 4, 5, 6])
    with pytest.raises(SkillswitchError, match="layout"):
        ReplayBuffer(8, 2, 1, component_names=["a"]).load_state_dict(state)

    with pytest.raises(SkillswitchError, match="goal_distance"):
        buffer.add_batch(np.zeros((1, 2)), np.zeros((1, 1)), np.zeros(1), np.zeros((1, 2)),
                         np.zeros(1), reward_components={"a": np.zeros(1), "b": np.zeros(1)})
    with pytest.raises(SkillswitchError, match="reward components must be exactly"):
        buffer.add_batch(np.zeros((1, 2)), np.zeros((1, 1)), np.zeros(1), np.zeros((1, 2)),
                         np.zeros(1), reward_components={"a": np.zeros(1)}, goal_distance=np.zeros(1))
    with pytest.raises(SkillswitchError, match="obs"):
        buffer.add_batch(np.zeros((1, 3)), np.zeros((1, 1)), np.zeros(1), np.zeros((1, 2)),
                         np.zeros(1), reward_components={"a": np.zeros(1), "b": np.zeros(1)}, goal_distance=np.zeros(1))
    with pytest.raises(SkillswitchError, match="empty"):
        ReplayBuffer(4, 2, 1).sample(np.random.default_rng(0), 2)


def test_replay_keeps_row_extras_of_their_declared_shape_through_a_checkpoint(tmp_path):
    buffer = ReplayBuffer(4, 2, 1, extra_names=["distance", "actor_inputs"], extra_shapes={"actor_inputs": (3,)})
    i = np.arange(6, dtype=np.float32)
    rows = np.stack([i, 10 * i, 100 * i], 1)
    buffer.add_batch(np.zeros((6, 2)), np.zeros((6, 1)), i, np.zeros((6, 2)), np.zeros(6), distance=i, actor_inputs=rows)
    batch = buffer.sample(np.random.default_rng(0), batch_size=5, n_batches=2)
    assert batch["actor_inputs"].shape == (2, 5, 3) and batch["distance"].shape == (2, 5)
    np.testing.assert_array_equal(batch["actor_inputs"], batch["reward"][..., None] * [1, 10, 100])
    np.savez(tmp_path / "replay.npz", **buffer.state_dict())
    with np.load(tmp_path / "replay.npz") as data:
        restored = ReplayBuffer(4, 2, 1, extra_names=["distance", "actor_inputs"], extra_shapes={"actor_inputs": (3,)})
        restored.load_state_dict(dict(data))
        np.testing.assert_array_equal(restored.state_dict()["actor_inputs"][:, 2], [200, 300, 400, 500])
        with pytest.raises(SkillswitchError, match="layout"):   # the same names, another row shape
            ReplayBuffer(4, 2, 1, extra_names=["distance", "actor_inputs"],
                         extra_shapes={"actor_inputs": (2,)}).load_state_dict(dict(data))
    with pytest.raises(SkillswitchError, match="actor_inputs.*shape"):
        buffer.add_batch(np.zeros((1, 2)), np.zeros((1, 1)), np.zeros(1), np.zeros((1, 2)), np.zeros(1),
                         distance=np.zeros(1), actor_inputs=np.zeros((1, 2)))
    with pytest.raises(SkillswitchError, match="not among the extras"):
        ReplayBuffer(4, 2, 1, extra_names=["distance"], extra_shapes={"actor_inputs": (3,)})


def test_replay_leaves_derived_extras_out_of_a_checkpoint_and_computes_them_again(tmp_path):
    """A derived extra (e.g. frozen networks' outputs on the observations) is not saved; a restore derives it."""
    derive = lambda columns: {"double": 2 * np.asarray(columns["obs"])}
    make = lambda capacity: ReplayBuffer(capacity, 2, 1, extra_names=["double"], extra_shapes={"double": (2,)},
                                         derive=derive, derived_names=["double"])
    buffer = make(4)
    obs = np.arange(12, dtype=np.float32).reshape(6, 2)
    buffer.add_batch(obs, np.zeros((6, 1)), np.arange(6.0), obs + 1, np.zeros(6), double=2 * obs)
    state = buffer.state_dict()
    assert "double" not in state and len(state["obs"]) == 4
    for capacity in (4, 8):   # the same rows back, or re-added into a buffer of another size
        restored = make(capacity)
        restored.load_state_dict(state)
        batch = restored.sample(np.random.default_rng(0), 16)
        np.testing.assert_array_equal(batch["double"], 2 * batch["obs"])
        assert set(np.unique(batch["reward"])) <= {2, 3, 4, 5}
    with pytest.raises(SkillswitchError, match="need `derive`"):
        ReplayBuffer(4, 2, 1, extra_names=["double"], derived_names=["double"])


@pytest.mark.parametrize("values, match", [
    ({"tau": 1.5}, r"SACConfig\.tau = 1\.5 is out of range; valid: a number in \(0, 1\]"),
    ({"gamma": 1.0}, r"SACConfig\.gamma = 1\.0 is out of range; valid: a number in \[0, 1\)"),
    ({"lr": 0}, r"SACConfig\.lr"),
    ({"batch_size": 0}, r"SACConfig\.batch_size = 0 is out of range; valid: an integer >= 1"),
    ({"hidden": []}, r"SACConfig\.hidden = \(\) is out of range; valid: a non-empty list"),
    ({"hidden": [256, "x"]}, r"SACConfig\.hidden"),
    ({"critic_layernorm": "yes"}, r"SACConfig\.critic_layernorm"),
    ({"log_std_min": 1.0, "log_std_max": 0.0}, r"SACConfig\.log_std_max = 0\.0 must exceed log_std_min"),
    ({"policy_delay": 0}, r"SACConfig\.policy_delay = 0 is out of range; valid: an integer in \[1, 10\]"),
    ({"n_step": 3}, r"^sac\.n_step was removed \(no recipe used it\); only its old default 1 is accepted, got 3$"),
    ({"matmul_dtype": "bfloat16"}, r"sac\.matmul_dtype was removed .* 'float32' is accepted, got 'bfloat16'"),
    ({"crossq": True}, r"sac\.crossq was removed"),
    ({"taw": 0.01}, r"unknown SACConfig key\(s\) 'taw'; valid keys: hidden, batch_size, .*tau"),
])
def test_bad_config_values_and_keys_raise(values, match):
    with pytest.raises(SkillswitchError, match=match):
        sac.SACConfig.from_dict(values)


def test_removed_options_are_accepted_at_their_old_defaults():
    """Shipped policies' configs name every option there ever was, at the value it had."""
    old = {"n_step": 1, "actor_start": 0, "crossq": False, "critic_hidden": None, "adam_b1": 0.9,
           "batch_renorm_momentum": 0.99, "batch_renorm_warmup": 100_000, "matmul_dtype": "float32"}
    assert sac.SACConfig.from_dict({**old, "policy_delay": 2}) == sac.SACConfig(policy_delay=2)


def test_config_from_yaml_style_dict():
    config = sac.SACConfig.from_dict({"hidden": [64, 64], "gamma": 0.995, "target_entropy": -3})
    assert config.hidden == (64, 64) and config.gamma == 0.995
    assert sac.SACConfig.from_dict(config.to_dict()) == config
    assert hash(config) == hash(sac.SACConfig.from_dict(config.to_dict()))


# ------------------------------------------------------------------ learning
PENDULUM_STEPS = 5_000   # seed 0 first scores above -250 at the 4,000-step evaluation
START_STEPS = 1_000
EVAL_EVERY = 1_000


def evaluate_pendulum(state, episodes=5, seed=1_000):
    env = gym.make("Pendulum-v1")
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total, done = 0.0, False
        while not done:
            action = np.asarray(sac.act(state, obs, None, deterministic=True))
            obs, reward, terminated, truncated, _ = env.step(2.0 * action)
            total += reward
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def train_pendulum(config, seed=0):
    """Train on Pendulum-v1 (actions scaled by 2); the best evaluation and when it came.

    Stops at the first evaluation above -250: the claim is "solved within
    5k env steps", and stopping keeps the test short.
    """
    env = gym.make("Pendulum-v1")
    rng = np.random.default_rng(seed)
    key, k_init = jax.random.split(jax.random.PRNGKey(seed))
    state = sac.init(k_init, 3, 1, config)
    buffer = ReplayBuffer(PENDULUM_STEPS, 3, 1)
    obs, _ = env.reset(seed=seed)
    best = (-np.inf, None)
    for step in range(1, PENDULUM_STEPS + 1):
        if step <= START_STEPS:
            action = rng.uniform(-1, 1, 1).astype(np.float32)
        else:
            key, k_act = jax.random.split(key)
            action = np.asarray(sac.act(state, obs, k_act))
        next_obs, reward, terminated, truncated, _ = env.step(2.0 * action)
        # Pendulum only truncates (200 steps): `terminated` stays 0, targets bootstrap.
        buffer.add_batch(obs[None], action[None], np.array([reward]), next_obs[None],
                         np.array([terminated]))
        obs = env.reset()[0] if terminated or truncated else next_obs
        if step > START_STEPS and step % 50 == 0:
            state, _ = sac.update_many(state, buffer.sample(rng, config.batch_size, 50))
        if step > START_STEPS and step % EVAL_EVERY == 0:
            score = evaluate_pendulum(state)
            best = max(best, (score, step))
            if score > -250:
                break
    return best


def test_sac_solves_pendulum_within_5k_steps():
    config = sac.SACConfig(gamma=0.99, tau=0.005, lr=1e-3)
    score, step = train_pendulum(config)
    assert score > -250, f"best mean return {score:.0f} (at step {step}) after {PENDULUM_STEPS} steps"


def test_wrapped_replay_resumes_with_identical_samples():
    from skillswitch.learn.replay import ReplayBuffer

    rng = np.random.default_rng(0)
    buf = ReplayBuffer(10, 2, 1, component_names=("a",))
    for _ in range(7):  # 14 transitions into 10 rows: wrapped
        n = 2
        buf.add_batch(rng.normal(size=(n, 2)), rng.normal(size=(n, 1)), rng.normal(size=n),
                      rng.normal(size=(n, 2)), np.zeros(n), reward_components={"a": rng.normal(size=n)})
    restored = ReplayBuffer(10, 2, 1, component_names=("a",))
    restored.load_state_dict(buf.state_dict())
    a = buf.sample(np.random.default_rng(5), 4, 3)
    b = restored.sample(np.random.default_rng(5), 4, 3)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])
