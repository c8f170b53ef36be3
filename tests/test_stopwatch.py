"""The mission's stage stopwatch: blocks add up per stage, the sim split charges LiDAR apart, overhead is tiny."""

import time

import pytest

from mjexplore.mission.stopwatch import Stopwatch


def _spin(seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def test_blocks_add_up_per_stage_also_on_break_and_error():
    watch = Stopwatch(("a", "b"))
    for _ in range(3):
        with watch("a"):
            _spin(0.002)
            break
    with pytest.raises(ValueError), watch("b"):
        _spin(0.003)
        raise ValueError
    assert list(watch.totals) == ["a", "b"]
    assert 0.002 <= watch.totals["a"] < 0.05
    assert 0.003 <= watch.totals["b"] < 0.05


def test_split_charges_the_inner_count_to_inner_and_the_rest_to_outer():
    watch = Stopwatch(("physics", "lidar"))
    counter = {"lidar_s": 10.0}
    split = watch.split("physics", "lidar", lambda: counter["lidar_s"])
    for _ in range(2):
        with split:
            _spin(0.004)
            counter["lidar_s"] += 0.001  # as if 1 ms of the block were LiDAR
    assert watch.totals["lidar"] == pytest.approx(0.002)
    assert 0.006 <= watch.totals["physics"] < 0.1


def test_unknown_stage_names_the_stages():
    with pytest.raises(KeyError, match="unknown stage 'mapp'.*mapping"):
        Stopwatch(("mapping",))("mapp")


def test_overhead_per_block_is_under_two_microseconds():
    watch = Stopwatch(("control",))
    n = 20_000
    best = float("inf")
    for _ in range(3):  # the best of three: the machine is shared
        t0 = time.perf_counter()
        for _ in range(n):
            with watch("control"):
                pass
        best = min(best, (time.perf_counter() - t0) / n)
    assert best < 2e-6
