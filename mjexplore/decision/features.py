"""Frontier feature layers: what the classic planners weigh, drawn at each frontier centre's pixel.

Why: a convolutional policy sees a few pixels around each candidate, while nearest frontier, MinPos and
information gain decide on path costs over the whole map, visible area and teammates' goals. Given these as
input layers (issue "learned planners": geodesic cost, information gain, teammates' goals), each planner's
utility is a per-pixel function of the layers, so a network can imitate any of them and learn to do better.

Layers, each (S, S) float32, zero off the frontier pixels (the frontier layer says where they are), all in
[0, 1]; values of several frontiers in one pixel: the first (largest) frontier's, as the action mask takes it:

- ``cost``: the robot's path cost to the frontier centre over the largest such cost of its candidates.
- ``teammate_cost``: the nearest known teammate's path cost, on the same scale (clipped at 1; 1 with none).
- ``gain``: the unknown area visible from the centre over the largest gain.
- ``separation``: distance to the nearest teammate anchor (its known goal, else its last known position)
  over the LiDAR range, clipped at 1 (information gain's coordination term; 1 with no teammate known).
- ``claimed``: 1 where a teammate is known to pursue a goal within the claim radius.

Values are rounded to float16, the precision imitation data stores. The scales are the largest over all the
view's frontiers, while information gain normalises over the unclaimed ones only; the two differ when the
farthest (or richest) frontier is claimed, so its utility is a per-pixel function of the layers up to that
factor (a candidate for the next feature version; checkpoints trained on these layers expect them as they are).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjexplore.decision.observation import Observation
from mjexplore.decision.selectors.base import RobotView

FEATURE_LAYERS = ("cost", "teammate_cost", "gain", "separation", "claimed")


def frontier_values(view: RobotView, claim_radius_m: float) -> np.ndarray:
    """(F, 5) float32 feature values of each frontier of ``view`` (columns in `FEATURE_LAYERS` order).

    The view must carry information gains (a selector with ``uses_info_gain``); NaN gains count as 0.
    """
    n_f = len(view.frontiers)
    out = np.zeros((n_f, len(FEATURE_LAYERS)), dtype=np.float32)
    if n_f == 0:
        return out
    own = np.asarray(view.path_cost_m, dtype=np.float64)
    finite = np.isfinite(own)
    scale = max(float(own[finite].max()) if finite.any() else 1.0, 1e-6)
    out[:, 0] = np.where(finite, np.minimum(own / scale, 1.0), 1.0)
    known = [j for j in view.others() if np.isfinite(view.teammate_xy[j]).all()]
    if known:
        mate = view.costs_from(view.teammate_xy[known])
        out[:, 1] = np.where(np.isfinite(mate), np.minimum(mate / scale, 1.0), 1.0)
    else:
        out[:, 1] = 1.0
    gain = np.nan_to_num(np.array([f.info_gain_m2 for f in view.frontiers], dtype=np.float64), nan=0.0)
    out[:, 2] = gain / max(float(gain.max()), 1e-9)
    sep = view.teammate_separation(view.centres_xy)
    out[:, 3] = 1.0 if sep is None else sep
    out[:, 4] = view.claimed(claim_radius_m)
    # At float16 precision, as imitation data stores them: acting sees exactly what training saw.
    return out.astype(np.float16).astype(np.float32)


def feature_layers(view: RobotView, obs: Observation, claim_radius_m: float) -> np.ndarray:
    """(5, S, S) float32 layers of ``view``'s frontiers drawn at their pixels in ``obs`` (frontiers in view order);
    ``claimed`` marks frontiers within ``claim_radius_m`` of a teammate's goal (the planner's claim radius)."""
    s = obs.size
    layers = np.zeros((len(FEATURE_LAYERS), s, s), dtype=np.float32)
    values = frontier_values(view, claim_radius_m)
    px = obs.frontier_px
    # Reversed, so that of several frontiers in one pixel the first (largest) is written last and stays.
    for k in range(len(px) - 1, -1, -1):
        layers[:, px[k, 0], px[k, 1]] = values[k]
    return layers


def feature_layers_on(view: RobotView, obs: Observation, claim_radius_m: float) -> np.ndarray:
    """(5, S, S) float32 layers of ``view``'s frontiers drawn on another observation of the same map (the
    team's: the centralised actor's head for this robot reads them on the merged map)."""
    if not view.frontiers:
        return np.zeros((len(FEATURE_LAYERS), obs.size, obs.size), dtype=np.float32)
    return feature_layers(view, dataclasses.replace(obs, frontier_px=obs.pixel_of(view.centres_xy)), claim_radius_m)
