"""Transition smoothness on hand-built records whose answers are known."""
import numpy as np
import pytest

from skillswitch.evaluate.rollout import DT
from skillswitch.evaluate.transitions import (DEBOUNCE_STEPS, FALL_HORIZON_STEPS, WINDOW_STEPS, leader_changes,
                                              robot_transitions, transition_statistics)
from skillswitch.tasks.goal import EXPERTS

TROT, BOUND, GALLOP, RECOVERY = (EXPERTS.index(n) for n in ("trot", "bound", "gallop", "recovery"))


def leader_of(*runs):
    """A leader record from (expert, steps) runs."""
    return np.concatenate([np.full(n, e) for e, n in runs])


def still(T):
    """velocity (T, 3), forward speed, roll and pitch of a robot that stands still and level."""
    return np.zeros((T, 3)), np.zeros(T), np.zeros(T), np.zeros(T)


def test_a_change_counts_once_it_has_led_for_the_debounce_time():
    assert leader_changes(leader_of((TROT, 40), (BOUND, 40))) == [(40, TROT, BOUND)]
    # a change that reverts within the debounce window is no change at all
    assert leader_changes(leader_of((TROT, 40), (BOUND, DEBOUNCE_STEPS - 1), (TROT, 40))) == []
    # flicker A B A B ... is none either; the change after it is dated to its own start
    flicker = [(TROT if k % 2 else BOUND, 2) for k in range(10)]
    assert leader_changes(leader_of((TROT, 30), *flicker, (GALLOP, 30))) == [(50, TROT, GALLOP)]
    # a flicker to a third expert between two long stretches: one change, when the new leader takes over
    assert leader_changes(leader_of((TROT, 30), (GALLOP, 2), (BOUND, 30))) == [(32, TROT, BOUND)]
    # the first stretch that holds sets the initial leader; it is no change
    assert leader_changes(leader_of((RECOVERY, 2), (TROT, 30))) == []


def test_a_step_in_velocity_gives_the_known_acceleration_and_jerk():
    T, k = 100, 50
    leader = leader_of((TROT, k), (BOUND, T - k))
    velocity, speed, roll, pitch = still(T)
    velocity[k:, 0] = 1.0           # 1 m/s more from the step of the change: a = 1 / dt, j = 1 / dt^2
    (t,) = robot_transitions(leader, velocity, speed, roll, pitch, [])
    assert (t.step, t.source, t.target) == (k, "trot", "bound")
    assert t.peak_acceleration == pytest.approx(1.0 / DT) == pytest.approx(25.0)
    assert t.peak_jerk == pytest.approx(1.0 / DT ** 2) == pytest.approx(625.0)
    # outside the +-WINDOW_STEPS window the same step is not seen
    velocity[:] = 0.0
    velocity[k + WINDOW_STEPS + 2:, 0] = 1.0
    assert robot_transitions(leader, velocity, speed, roll, pitch, [])[0].peak_acceleration == 0.0


def test_speed_drop_attitude_excursion_and_falls_after_a_change():
    T, k = 200, 80
    leader = leader_of((GALLOP, k), (BOUND, T - k))
    velocity, speed, roll, pitch = still(T)
    speed[:] = 2.0
    speed[k + 3:k + 6] = 1.2        # lost 0.8 m/s just after the change
    pitch[k - 2] = -4.0
    pitch[k + 4] = 11.0             # excursion max - min = 15 deg
    roll[k + WINDOW_STEPS + 1] = 30.0   # outside the window: not seen
    (t,) = robot_transitions(leader, velocity, speed, roll, pitch, [k + FALL_HORIZON_STEPS])
    assert t.speed_drop == pytest.approx(0.8)
    assert t.pitch_excursion == pytest.approx(15.0) and t.roll_excursion == 0.0
    assert t.fell
    assert not robot_transitions(leader, velocity, speed, roll, pitch, [k + FALL_HORIZON_STEPS + 1])[0].fell
    assert not robot_transitions(leader, velocity, speed, roll, pitch, [k - 1])[0].fell   # the fall came first
    speed[k:] = 2.5                 # speeding up costs nothing
    assert robot_transitions(leader, velocity, speed, roll, pitch, [])[0].speed_drop == 0.0


def test_changes_into_or_out_of_recovery_are_not_gait_changes():
    T = 150
    leader = leader_of((TROT, 50), (RECOVERY, 30), (BOUND, 70))
    assert len(leader_changes(leader)) == 2
    assert robot_transitions(leader, *still(T), []) == []


def test_batch_statistics_sum_up_every_robot():
    T = 120
    weights = np.zeros((T, 2, len(EXPERTS)))
    weights[:, 0, TROT] = 1.0
    weights[60:, 0, [TROT, BOUND]] = (0.3, 0.7)    # robot 0: trot -> bound at 60, with a fall at 70
    weights[:, 1, GALLOP] = 0.9                    # robot 1: gallop throughout
    velocity, speed, roll, pitch = (np.stack((a, a), axis=1) for a in still(T))
    out = transition_statistics(weights, velocity, speed, roll, pitch, [[70], []])
    assert out["count"] == 1 and out["per_episode"] == 0.5 and out["falls_within_2s"] == 1
    assert out["pairs"] == {"trot->bound": 1} and out["peak_jerk_mean"] == 0.0
    none = transition_statistics(weights[:, 1:], velocity[:, 1:], speed[:, 1:], roll[:, 1:], pitch[:, 1:], [[]])
    assert none["count"] == 0 and none["peak_jerk_mean"] is None and none["speed_drop_mean"] is None
