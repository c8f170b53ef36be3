"""Per-robot idle and stuck time (`ActivityClock`), on hand-made tick sequences."""

import numpy as np
import pytest

from mjexplore.mission.activity import ActivityClock

DT = 0.1


def drive(clock, xs, has_goal=True, held=False, t0=0.0):
    """Feed one robot's x positions, one per tick; returns the time after the last tick."""
    t = t0
    for x in xs:
        clock.tick(t, t + DT, np.array([[x, 0.0]]), np.array([has_goal]), np.array([held]))
        t += DT
    return t


def test_time_without_a_goal_is_idle_and_never_stuck():
    clock = ActivityClock(1, progress_m=0.3, stuck_after_s=3.0)
    drive(clock, [0.0] * 50, has_goal=False)
    assert clock.idle_s[0] == pytest.approx(5.0) and clock.stuck_s[0] == 0.0


def test_a_short_stop_is_not_stuck_a_long_one_counts_whole():
    clock = ActivityClock(1, progress_m=0.3, stuck_after_s=3.0)
    t = drive(clock, np.arange(10) * 0.1)  # driving at 1 m/s
    t = drive(clock, [0.9] * 20, t0=t)  # a 2 s turn on the spot: normal driving
    assert clock.stuck_s[0] == 0.0
    t = drive(clock, 0.9 + np.arange(1, 6) * 0.1, t0=t)
    drive(clock, [1.4] * 50, t0=t)  # pinned for 5 s: all of it counts once it has lasted 3 s
    assert clock.stuck_s[0] == pytest.approx(5.0, abs=DT + 1e-9)
    assert clock.idle_s[0] == 0.0


def test_creeping_below_the_progress_distance_is_stuck():
    clock = ActivityClock(1, progress_m=0.3, stuck_after_s=3.0)
    drive(clock, np.arange(60) * 0.004)  # 24 cm in 6 s: never 30 cm from where it last made progress
    assert clock.stuck_s[0] == pytest.approx(6.0, abs=1e-9)


def test_right_of_way_waits_count_and_overlaps_are_counted_once():
    clock = ActivityClock(1, progress_m=0.3, stuck_after_s=3.0)
    t = drive(clock, [0.0] * 10, held=True)  # waiting 1 s for a teammate with priority
    assert clock.stuck_s[0] == pytest.approx(1.0)
    drive(clock, [0.0] * 30, held=True, t0=t)  # still waiting: the no-progress stretch (4 s) covers the first second
    assert clock.stuck_s[0] == pytest.approx(4.0)


def test_a_goal_given_up_counts_the_stretch_the_navigator_reports():
    clock = ActivityClock(2, progress_m=0.3, stuck_after_s=3.0)
    xy = np.zeros((2, 2))
    t = 0.0
    for k in range(400):  # robot 0 goes back and forth over 1 m (progress each time), robot 1 cruises
        xy[0, 0] = abs((k % 20) - 10) * 0.1
        xy[1, 0] = k * 0.1
        clock.tick(t, t + DT, xy, np.array([True, True]), np.array([False, False]))
        t += DT
    assert clock.stuck_s.tolist() == [0.0, 0.0]
    clock.gave_up(0, since_s=5.0, now_s=t)  # its navigator found it dithering since t = 5 s
    assert clock.stuck_s[0] == pytest.approx(t - 5.0) and clock.stuck_s[1] == 0.0
    clock.gave_up(0, since_s=10.0, now_s=t)  # already counted
    assert clock.stuck_s[0] == pytest.approx(t - 5.0)


def test_bad_thresholds_are_refused():
    with pytest.raises(ValueError, match="stuck_after_s"):
        ActivityClock(1, progress_m=0.3, stuck_after_s=0.0)
