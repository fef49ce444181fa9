"""MCP composition against a brute-force product of densities."""
import numpy as np
import pytest

from skillswitch.policies.mcp import compose


def brute_force(mus, sigmas, weights):
    """Mean and std of prod_i N(x; mu_i, sigma_i)^w_i, normalised numerically on a grid."""
    x = np.linspace(-20, 20, 400001)
    log_density = sum(w * (-0.5 * ((x - m) / s) ** 2 - np.log(s)) for m, s, w in zip(mus, sigmas, weights))
    p = np.exp(log_density - log_density.max())
    p /= np.trapezoid(p, x)
    mean = np.trapezoid(p * x, x)
    return mean, np.sqrt(np.trapezoid(p * (x - mean) ** 2, x))


@pytest.mark.parametrize("seed", range(5))
def test_product_weighting_is_the_product_of_densities(seed):
    rng = np.random.default_rng(seed)
    E = 5
    mus = rng.uniform(-2, 2, E)
    sigmas = rng.uniform(0.2, 1.5, E)
    weights = rng.dirichlet(np.ones(E))
    mean, log_std = compose(mus[:, None], np.log(sigmas)[:, None], weights)
    want_mean, want_std = brute_force(mus, sigmas, weights)
    assert mean[0] == pytest.approx(want_mean, abs=1e-6)
    assert np.exp(log_std[0]) == pytest.approx(want_std, rel=1e-5)


def test_paper_variant_differs_unless_stds_are_equal():
    mus, sig = np.array([[0.0], [1.0]]), np.array([[0.5], [1.0]])
    w = np.array([0.5, 0.5])
    product = compose(mus, np.log(sig), w, "product")
    paper = compose(mus, np.log(sig), w, "paper")
    assert product[0][0] != pytest.approx(paper[0][0])
    # with equal stds both reduce to the weighted mean of the means
    eq = np.log(np.full((2, 1), 0.7))
    assert compose(mus, eq, w, "product")[0][0] == pytest.approx(compose(mus, eq, w, "paper")[0][0]) == pytest.approx(0.5)


def test_one_dominant_expert_and_batched_shapes():
    rng = np.random.default_rng(0)
    means, log_stds = rng.normal(size=(5, 7, 12)), rng.normal(size=(5, 7, 12)) * 0.3
    weights = np.zeros((7, 5))
    weights[:, 2] = 1.0
    mean, log_std = compose(means, log_stds, weights)
    np.testing.assert_allclose(mean, means[2])
    np.testing.assert_allclose(log_std, log_stds[2])
    assert compose(means, log_stds, rng.dirichlet(np.ones(5), size=7))[0].shape == (7, 12)
