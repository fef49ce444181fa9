"""The gait classifier on synthetic footfalls of every gait, with noise, and on irregular ones."""
import numpy as np
import pytest

from skillswitch.evaluate.gait_classifier import classify_gait
from skillswitch.gaits import pattern

# our contact patterns, and the classifier's name for each
CASES = [("trot", "trot"), ("pace", "pace"), ("bound", "bound"), ("gallop", "gallop"), ("rotary_gallop", "gallop")]


def footfalls(name, period=0.4, dt=0.04, seconds=6.0, jitter_s=0.0, flip=0.0, seed=0, mirror=False):
    """(T, 4) contacts of a gait, with per-stride touchdown jitter and random sample flips."""
    rng = np.random.default_rng(seed)
    p = pattern(name)
    offsets = np.array(p.offsets)
    if mirror:  # the other lead: swap left and right
        offsets = offsets[[1, 0, 3, 2]]
    t = np.arange(0.0, seconds, dt)
    n_strides = int(seconds / period) + 2
    shift = rng.normal(0.0, jitter_s / period, size=(n_strides, 4)) if jitter_s else np.zeros((n_strides, 4))
    stride = np.floor(t / period).astype(int)
    rel = np.mod(t[:, None] / period - offsets - shift[stride], 1.0)
    contact = rel < p.duty
    if flip:
        contact ^= rng.uniform(size=contact.shape) < flip
    return contact


@pytest.mark.parametrize("name, expected", CASES)
def test_clean_footfalls_at_control_rate(name, expected):
    est = classify_gait(footfalls(name), dt=0.04)
    assert est.gait == expected
    assert est.period_s == pytest.approx(0.4, abs=0.04)
    np.testing.assert_allclose(est.duty, pattern(name).duty, atol=0.1)  # one sample = 0.1 stride


@pytest.mark.parametrize("name, expected", CASES)
def test_noisy_footfalls_at_200_hz(name, expected):
    contact = footfalls(name, period=0.36, dt=0.005, seconds=8.0, jitter_s=0.008, flip=0.01, seed=1)
    est = classify_gait(contact, dt=0.005)
    assert est.gait == expected, est
    assert est.period_s == pytest.approx(0.36, abs=0.02)


def test_gallop_with_the_other_lead():
    assert classify_gait(footfalls("gallop", dt=0.005, mirror=True), dt=0.005).gait == "gallop"


def test_pronk_and_walk():
    t = np.arange(0, 6, 0.01)
    pronk = np.repeat((np.mod(t / 0.4, 1) < 0.3)[:, None], 4, axis=1)
    assert classify_gait(pronk, dt=0.01).gait == "pronk"
    # lateral-sequence walk, duty 0.75: FL 0, FR .5, RL .75, RR .25 -> ours FR, FL, RR, RL
    offsets = np.array([0.5, 0.0, 0.25, 0.75])
    walk = np.mod(t[:, None] / 0.8 - offsets, 1) < 0.75
    assert classify_gait(walk, dt=0.01).gait == "walk"


def test_irregular_and_static_footfalls_are_none():
    rng = np.random.default_rng(5)
    # each foot lifts at random times for random durations: no stride, no phase relation
    contact = np.ones((600, 4), dtype=bool)
    for foot in range(4):
        t = 0
        while t < 600:
            t += rng.integers(3, 40)
            contact[t:t + rng.integers(2, 15), foot] = False
    est = classify_gait(contact, dt=0.01)
    assert est.gait == "none" and est.reason
    assert classify_gait(np.ones((300, 4), bool), dt=0.04).gait == "none"
    # a trot whose rear feet drift in phase against the front: irregular
    drift = footfalls("trot", dt=0.01, seconds=6.0)
    t = np.arange(len(drift)) * 0.01
    drift[:, 2:] = np.mod(t[:, None] / 0.33 - [0.0, 0.5], 1.0) < 0.5
    assert classify_gait(drift, dt=0.01).gait == "none"


def test_chatter_at_control_rate_is_neither_a_step_nor_a_gait():
    """A foot that taps every other 25 Hz sample in its stance keeps the stride (0.4 s) and
    its phase, and chatter alone (no stride under it) is no gait."""
    contact = footfalls("pace")
    chatter = contact.copy()
    stance_taps = contact & (np.arange(len(contact))[:, None] % 2 == 1)  # every other stance sample lifts
    chatter[stance_taps & np.roll(contact, 1, axis=0) & np.roll(contact, -1, axis=0)] = False
    assert (chatter != contact).any()
    est = classify_gait(chatter, dt=0.04)
    assert est.gait == "pace" and est.period_s == pytest.approx(0.4, abs=0.04)
    bound = footfalls("bound")
    early_taps = bound.copy()
    early_taps[np.flatnonzero(bound[:, 2])[::3], :2] = True  # front feet brush the floor during the rear stance
    assert classify_gait(early_taps, dt=0.04).gait == "bound"
    taps = np.zeros((150, 4), bool)
    taps[::2] = True  # all feet tapping together at 12.5 Hz
    assert classify_gait(taps, dt=0.04).gait == "none"
