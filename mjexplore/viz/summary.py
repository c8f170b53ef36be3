"""``final.png``: one picture of a whole mission (the explored map with every trail and the goals reached, the
coverage curve, the key figures), rather than the video's last frame."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import cv2
import numpy as np

from mjexplore.maps.grid import GridMap
from mjexplore.viz.strip import draw_curve, draw_legend, nice_ceiling, put_text
from mjexplore.viz.video import BLOCK_PX, MapPanelStyle, RobotMarker, rgb255, draw_map_panel, pad_to_block, \
    world_to_panel_px


def draw_summary(classes: np.ndarray, frame: GridMap, size_px: int, robots: Sequence[RobotMarker], end,
                 curve_t: np.ndarray, curve_cov: np.ndarray, style: MapPanelStyle = MapPanelStyle()) -> np.ndarray:
    """(H, W, 3) uint8: the map (S x S) on the left; the coverage curve, figures and legend on the right.

    Args:
        robots: markers with whole trails (goals and plans are not drawn).
        end: a `mjexplore.viz.frames.MissionEnd` (figures, goals reached, time limit).
    """
    k = size_px / 512
    bare = [dataclasses.replace(r, goal_xy=None, planned_xy=np.zeros((0, 2))) for r in robots]
    panel = draw_map_panel(classes, frame, size_px, bare, np.zeros((0, 2)), [], [],
                           dataclasses.replace(style, trail_alpha=0.8))
    outline = rgb255(style.outline)
    for r, goals in zip(robots, end.reached):
        for uv in world_to_panel_px(np.asarray(goals).reshape(-1, 2), frame, size_px):
            c = (int(round(uv[0])), int(round(uv[1])))
            cv2.circle(panel, c, max(3, round(5 * k)), outline, max(2, round(3 * k)), cv2.LINE_AA)
            cv2.circle(panel, c, max(3, round(5 * k)), rgb255(r.color), max(1, round(1.5 * k)), cv2.LINE_AA)
    side = np.empty((size_px, size_px, 3), dtype=np.uint8)
    side[:] = rgb255(style.background)
    t_end = float(curve_t[-1]) if len(curve_t) else 0.0
    t_max = nice_ceiling(max(30.0, t_end))
    limit = end.time_limit_s
    marks = [(limit, (0.9, 0.3, 0.3))] if np.isfinite(limit) and limit <= t_max else []
    curve_h = round(0.45 * size_px)
    draw_curve(side, (0, round(8 * k), size_px, curve_h), curve_t, curve_cov, t_max, style, k,
               title="team coverage (%) against simulated time", marks=marks)
    y = curve_h + round(34 * k)
    for line in end.lines:
        put_text(side, line, (round(14 * k), y), 0.5 * k, style.text, max(1, round(k)))
        y += round(22 * k)
    legend_h = round(0.16 * size_px)
    draw_legend(side, (round(14 * k), size_px - legend_h - round(8 * k), size_px - round(28 * k), legend_h),
                style, k)
    step = min(74 * k, (size_px - 28 * k) / max(1, len(robots)))
    for i, r in enumerate(robots):  # the team's colours, so the trails can be told apart
        cx = round(14 * k + i * step)
        cy = size_px - legend_h - round(22 * k)
        cv2.circle(side, (cx + round(6 * k), cy), max(3, round(6 * k)), rgb255(r.color), -1, cv2.LINE_AA)
        put_text(side, f"robot {i}", (cx + round(16 * k), cy + round(5 * k)), 0.42 * k, style.text)
    return pad_to_block(np.concatenate([panel, side], axis=1), BLOCK_PX)
