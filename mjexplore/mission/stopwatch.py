"""Wall time per mission stage, timed with ``with watch("mapping"): ...``.

The runner times several stages on every control tick (10 Hz per simulated second, for every robot), so a
stage's timer is a reusable object with ``__slots__`` and no allocation per use; entering and leaving one
costs two `time.perf_counter` calls and a dict update (well under a microsecond, see tests/test_stopwatch.py).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from time import perf_counter


class _Stage:
    """The timer of one stage: each ``with`` block adds its wall seconds to the watch's total."""

    __slots__ = ("_name", "_t0", "_totals")

    def __init__(self, totals: dict[str, float], name: str):
        self._totals = totals
        self._name = name
        self._t0 = 0.0

    def __enter__(self) -> None:
        self._t0 = perf_counter()

    def __exit__(self, *exc) -> None:
        self._totals[self._name] += perf_counter() - self._t0


class _Split:
    """Times a block and charges the part an inner counter grew by to ``inner``, the rest to ``outer``.

    Why: LiDAR runs inside `Simulation.step`, which counts its own LiDAR wall seconds (``lidar_wall_s``);
    the step's remaining time is physics (or the kinematic backend's motion).
    """

    __slots__ = ("_inner", "_inner0", "_outer", "_read", "_t0", "_totals")

    def __init__(self, totals: dict[str, float], outer: str, inner: str, read: Callable[[], float]):
        self._totals = totals
        self._outer, self._inner, self._read = outer, inner, read
        self._t0 = self._inner0 = 0.0

    def __enter__(self) -> None:
        self._t0, self._inner0 = perf_counter(), self._read()

    def __exit__(self, *exc) -> None:
        inner = self._read() - self._inner0
        self._totals[self._inner] += inner
        self._totals[self._outer] += perf_counter() - self._t0 - inner


class Stopwatch:
    """Accumulated wall seconds per named stage.

    ``with watch("planning"): ...`` adds the block's time to "planning" (also when it exits by ``break``,
    ``return`` or an exception). A stage's blocks must not nest inside themselves (one start time per
    stage); different stages may nest, and then both count the inner block.

    Args:
        stages: the stage names, in the order `totals` lists them.
    """

    __slots__ = ("_stages", "_started", "totals")

    def __init__(self, stages: Iterable[str]):
        self.totals: dict[str, float] = dict.fromkeys(stages, 0.0)
        """Wall seconds per stage so far."""
        self._stages = {name: _Stage(self.totals, name) for name in self.totals}
        self._started = perf_counter()

    def elapsed_s(self) -> float:
        """Wall seconds since the watch was made: the whole run, timed stages or not."""
        return perf_counter() - self._started

    def __call__(self, stage: str) -> _Stage:
        try:
            return self._stages[stage]
        except KeyError:
            raise KeyError(f"unknown stage {stage!r}; the stages are {', '.join(self.totals)}") from None

    def split(self, outer: str, inner: str, read: Callable[[], float]) -> _Split:
        """A reusable timer whose blocks charge what ``read()`` (a running count of wall seconds spent in
        ``inner``) grew by to ``inner`` and the rest of the block's time to ``outer``."""
        for name in (outer, inner):
            self(name)
        return _Split(self.totals, outer, inner, read)
