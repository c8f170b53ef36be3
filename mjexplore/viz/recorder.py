"""Records an exploration as a video: the 3D top-down view beside the team-map panel, and a final PNG."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjexplore.mission.runner import Exploration
from mjexplore.viz.render import TopDownRenderer
from mjexplore.viz.video import RobotMarker, VideoWriter, compose_side_by_side, draw_map_panel, save_png
from mjexplore.world.builder import ROBOT_COLORS


class ExplorationRecorder:
    """A tick hook that draws a frame every ``frame_period_s`` of simulated time.

    Frames: one at the start, then one per period, then the final state when `close` is called.
    """

    def __init__(self, exp: Exploration, video_path: str | Path, frame_period_s: float = 0.5, fps: float = 10,
                 size_px: int = 512):
        self.exp = exp
        self.frame_period_s = frame_period_s
        self.size_px = size_px - size_px % 16
        self.renderer = TopDownRenderer(exp.world, self.size_px)
        self.writer = VideoWriter(video_path, fps=fps)
        self._next_s = 0.0
        self._last = None
        self.__call__(exp)

    def frame(self) -> np.ndarray:
        exp = self.exp
        team = exp.team_map()
        poses = exp.sim.true_poses()
        robots = []
        for i, nav in enumerate(exp.navigators):
            goal = exp.goals[i]
            planned = nav.controller.path if nav.path is not None else np.zeros((0, 2))
            robots.append(RobotMarker(
                xy=tuple(poses[i, :2]), yaw=float(poses[i, 2]), color=ROBOT_COLORS[i % len(ROBOT_COLORS)],
                trail_xy=np.array(exp.trails[i] + [tuple(poses[i, :2])]).reshape(-1, 2),
                goal_xy=None if goal is None else goal.xy, planned_xy=planned,
            ))
        from mjexplore.mapping.frontiers import find_frontiers

        classes = team.classes()
        frontiers = find_frontiers(classes, exp.frame, exp.config.frontier_min_size_cells, n_rays=8)
        centres = np.array([f.centre_xy for f in frontiers]).reshape(-1, 2)
        rnd = exp.comm.last_round
        links = rnd.pairs() if rnd is not None else []
        cov = exp.curve_cov[-1] if exp.curve_cov else 0.0
        lines = [f"t = {exp.sim.time_s:6.1f} s", f"coverage {100 * cov:5.1f} %",
                 f"{exp.selector.name}, {exp.world.n_robots} robots"]
        panel = draw_map_panel(classes, exp.frame, self.size_px, robots, centres, links, lines)
        return compose_side_by_side(self.renderer.render(exp.sim.data), panel)

    @property
    def next_s(self) -> float:
        """When the next frame is due (the event backend makes it an event, so frames keep their period)."""
        return self._next_s

    def __call__(self, exp: Exploration) -> None:
        if exp.sim.time_s + 1e-9 < self._next_s:
            return
        self._next_s = exp.sim.time_s + self.frame_period_s
        self._last = self.frame()
        self.writer.write(self._last)

    def close(self, png_path: str | Path | None = None) -> Path:
        """Add the final frame, finish the mp4, and write the last frame as PNG if asked."""
        self._last = self.frame()
        self.writer.write(self._last)
        path = self.writer.close()
        if png_path is not None:
            save_png(png_path, self._last)
        self.renderer.close()
        return path

    def discard(self) -> None:
        self.writer.discard()
        self.renderer.close()
