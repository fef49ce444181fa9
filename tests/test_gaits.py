"""Each contact pattern against its definition, in our FR, FL, RR, RL order."""
import numpy as np
import pytest

from skillswitch.errors import SkillswitchError
from skillswitch.gaits import PATTERNS, PhaseClock, pattern, phase_features

FR, FL, RR, RL = range(4)
PHASES = np.linspace(0.0, 1.0, 1000, endpoint=False)


def contacts(name):
    return pattern(name).desired_contact(PHASES)


def test_trot_moves_diagonal_pairs_together():
    c = contacts("trot")
    assert np.array_equal(c[:, FR], c[:, RL]) and np.array_equal(c[:, FL], c[:, RR])
    assert not np.any(c[:, FR] & c[:, FL])


def test_pace_moves_lateral_pairs_together():
    c = contacts("pace")
    assert np.array_equal(c[:, FR], c[:, RR]) and np.array_equal(c[:, FL], c[:, RL])
    assert not np.any(c[:, FR] & c[:, FL])


def test_bound_moves_front_pair_then_rear_pair():
    c = contacts("bound")
    assert np.array_equal(c[:, FR], c[:, FL]) and np.array_equal(c[:, RR], c[:, RL])
    assert not np.any(c[:, FR] & c[:, RR])
    # the rear pair lands half a stride after the front pair
    assert np.flatnonzero(c[:, RR])[0] == 500


def test_transverse_gallop_offsets_and_flight():
    g = pattern("gallop")
    # literature FL, FR, RL, RR = 0, .8, .7, .5 -> ours FR, FL, RR, RL
    assert g.offsets == (0.8, 0.0, 0.5, 0.7) and g.duty == 0.4
    c = contacts("gallop")
    assert not np.array_equal(c[:, FR], c[:, FL])  # pairs split: not a bound
    first_touch = {foot: np.flatnonzero(c[:, foot] & ~np.roll(c[:, foot], 1))[0] for foot in range(4)}
    assert first_touch == {FR: 800, FL: 0, RR: 500, RL: 700}


@pytest.mark.parametrize("name", list(PATTERNS))
def test_every_foot_stands_for_the_duty_factor(name):
    c = contacts(name)
    np.testing.assert_allclose(c.mean(axis=0), pattern(name).duty, atol=2e-3)


def test_duty_override_and_bad_values():
    assert pattern("trot", duty=0.6).desired_contact(np.array([0.55]))[0, FL]
    with pytest.raises(SkillswitchError, match="unknown gait 'walk'"):
        pattern("walk")
    with pytest.raises(SkillswitchError, match="duty"):
        pattern("trot", duty=1.0)


def test_phase_features_and_clock():
    np.testing.assert_allclose(phase_features(np.array([0.0, 0.25])), [[0.0, 1.0], [1.0, 0.0]], atol=1e-12)
    clock = PhaseClock(2, period=0.4, dt=0.04)
    clock.reset([0, 1], [0.0, 0.95])
    for _ in range(3):
        clock.advance()
    np.testing.assert_allclose(clock.phase, [0.3, 0.25])
    with pytest.raises(SkillswitchError, match="gait period"):
        PhaseClock(1, period=0.0, dt=0.04)
