"""LiDAR: a ring of MuJoCo rangefinders, the `Scan` it produces, and seeded sensor noise.

Each beam is a site on the robot base whose +z axis points along the beam, with a ``rangefinder``
sensor on it. MuJoCo reads -1 when nothing is hit within the cutoff; that becomes a max-range return
(``hit=False``), which the mapper uses to clear free space without marking an obstacle.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from numba import njit

from mjexplore.validation import require_nonnegative, require_prob, require_within
from mjexplore.world.lidar import LidarConfig, beam_angles


MIN_RANGE_M = 0.05
"""Noisy returns shorter than this are dropped (``valid=False``)."""


@functools.lru_cache(maxsize=32)
def _reported_angles(n_beams: int, fov_rad: float) -> np.ndarray:
    """The float32 angles a jitter-free scan reports: one read-only array shared by every such scan."""
    angles = beam_angles(n_beams, fov_rad).astype(np.float32)
    angles.setflags(write=False)
    return angles


@functools.lru_cache(maxsize=32)
def _all_valid(n_beams: int) -> np.ndarray:
    valid = np.ones(n_beams, dtype=bool)
    valid.setflags(write=False)
    return valid


@dataclass(frozen=True)
class Scan:
    """One LiDAR sweep of one robot, in the robot frame at ``pose``.

    Attributes:
        ranges_m: (B,) float32 measured range; max range where ``hit`` is False.
        angles_rad: (B,) float32 beam angles in the robot frame, as the sensor reports them (with jitter).
        hit: (B,) bool, True where the beam returned from an obstacle.
        valid: (B,) bool, False for dropped beams (no information at all).
        pose: (x_m, y_m, yaw_rad) of the sensor when it scanned, as the robot believes it (odometry/noise).
        time_s: simulation time of the sweep.
        max_range_m: the sensor's range.
        range_sigma_m, range_sigma_frac: the sensor's stated 1-sigma range noise (absolute, and per metre of
            range), as on a datasheet; the occupancy map sizes its inverse sensor model with it.

    A scan is a value: noise-free scans share one read-only ``angles_rad`` and ``valid`` array (writing to
    them raises); copy before changing any array.
    """

    ranges_m: np.ndarray
    angles_rad: np.ndarray
    hit: np.ndarray
    valid: np.ndarray
    pose: tuple[float, float, float]
    time_s: float
    max_range_m: float
    range_sigma_m: float = 0.0
    range_sigma_frac: float = 0.0

    def endpoints_world(self) -> np.ndarray:
        """(B, 2) float64 world (x, y) of each beam's end (hit point or max-range point)."""
        x, y, yaw = self.pose
        a = yaw + self.angles_rad.astype(np.float64)
        r = self.ranges_m.astype(np.float64)
        return np.stack([x + r * np.cos(a), y + r * np.sin(a)], axis=1)


@dataclass(frozen=True)
class LidarNoise:
    """Seeded sensor noise for robustness studies; the default is a perfect sensor."""

    range_sigma_m: float = 0.0
    """Gaussian range noise, absolute part (m)."""
    range_sigma_frac: float = 0.0
    """Gaussian range noise, proportional part (fraction of the true range)."""
    dropout_prob: float = 0.0
    """Probability that a beam returns nothing (``valid=False``)."""
    spurious_prob: float = 0.0
    """Probability that a beam reports a short return uniformly in (0, true range) (dust, glass)."""
    angle_sigma_rad: float = 0.0
    """Gaussian jitter of the reported beam angle."""

    def __post_init__(self) -> None:
        require_nonnegative(self, "range_sigma_m", "range_sigma_frac")
        # Wider than half a turn a jitter is a random direction; far wider, the float32 angles overflow to inf
        # and ray tracing never ends.
        require_within(self, "angle_sigma_rad", 0.0, np.pi)
        require_prob(self, "dropout_prob", "spurious_prob")

    @property
    def is_perfect(self) -> bool:
        return not any((self.range_sigma_m, self.range_sigma_frac, self.dropout_prob, self.spurious_prob,
                        self.angle_sigma_rad))


@njit(cache=True)
def _returns(raw, max_r):  # pragma: no cover - compiled
    """(float32 ranges, hit) of raw readings: a reading in [0, max_r) is a return, anything else (MuJoCo's -1
    for no hit, or the cutoff) is no return at ``max_r``."""
    n = raw.shape[0]
    ranges = np.empty(n, dtype=np.float32)
    hit = np.empty(n, dtype=np.bool_)
    for b in range(n):
        v = raw[b]
        h = v >= 0.0 and v < max_r
        hit[b] = h
        ranges[b] = v if h else max_r
    return ranges, hit


def make_scan(
    raw: np.ndarray,
    config: LidarConfig,
    pose: tuple[float, float, float],
    time_s: float,
    noise: LidarNoise,
    rng: np.random.Generator,
) -> Scan:
    """Turn raw rangefinder readings (-1 = no hit) into a `Scan`, applying ``noise``.

    Args:
        raw: (B,) float64 sensordata of the beams.
    """
    raw = np.asarray(raw, dtype=np.float64)
    max_r = config.max_range_m
    if noise.is_perfect:  # the common case (every robot, every sweep): shared read-only angles and validity
        ranges, hit = _returns(raw, float(max_r))
        return Scan(ranges_m=ranges, angles_rad=_reported_angles(config.n_beams, config.fov_rad),
                    hit=hit, valid=_all_valid(raw.shape[0]), pose=(float(pose[0]), float(pose[1]), float(pose[2])),
                    time_s=float(time_s), max_range_m=max_r)
    # MuJoCo reports -1 for no hit and clamps readings to the cutoff: both are "no return".
    hit = (raw >= 0.0) & (raw < max_r)
    true_r = np.where(hit, raw, max_r)
    ranges = true_r.copy()
    angles = beam_angles(config.n_beams, config.fov_rad)
    valid = np.ones(raw.shape, dtype=bool)
    n = raw.shape[0]
    sigma = noise.range_sigma_m + noise.range_sigma_frac * true_r
    noisy = ranges + sigma * rng.standard_normal(n)
    ranges = np.where(hit, noisy, ranges)  # a max-range "no return" stays a no-return
    if noise.spurious_prob > 0:
        spurious = rng.random(n) < noise.spurious_prob
        ranges = np.where(spurious, rng.random(n) * true_r, ranges)
        hit = hit | spurious
    if noise.dropout_prob > 0:
        valid = rng.random(n) >= noise.dropout_prob
    if noise.angle_sigma_rad > 0:
        angles = angles + noise.angle_sigma_rad * rng.standard_normal(n)
    # A return pushed to the range or beyond is no return; one pushed below the minimum is unusable
    # (clipping it would put an obstacle in the sensor itself).
    hit = hit & (ranges < max_r)
    valid = valid & (ranges >= MIN_RANGE_M)
    ranges = np.clip(ranges, 0.0, max_r)
    return Scan(
        ranges_m=ranges.astype(np.float32),
        angles_rad=angles.astype(np.float32),
        hit=hit,
        valid=valid,
        pose=(float(pose[0]), float(pose[1]), float(pose[2])),
        time_s=float(time_s),
        max_range_m=max_r,
        range_sigma_m=noise.range_sigma_m,
        range_sigma_frac=noise.range_sigma_frac,
    )
