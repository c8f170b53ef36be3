"""Video frames from mission snapshots: what the simulation hands over, and the composer that draws it.

The simulation side takes a `FrameState` (a few kilobytes: qpos, the map cells that changed, poses, goals,
LiDAR ends) and the composer turns it into a frame: the 3D view, the map panel and the strip under them. The
composer keeps what accumulates (the map, the trails, the coverage curve), so it can run in another process
(`run_worker`), in parallel with the simulation.
"""

from __future__ import annotations

import traceback
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from mjexplore.maps.grid import GridMap
from mjexplore.mapping.cells import UNKNOWN
from mjexplore.viz.scene import BeamSet, SceneRenderer, SceneStyle
from mjexplore.viz.strip import draw_strip, nice_ceiling
from mjexplore.viz.video import BLOCK_PX, RGB, MapPanelStyle, RobotMarker, VideoWriter, draw_map_panel, save_png


@dataclass(frozen=True)
class VideoSetup:
    """What the composer needs once: the model to draw, the map frame, the look of the video, where it goes."""

    model: mujoco.MjModel
    frame: GridMap
    """The team map's frame (`Exploration.frame`)."""
    n_robots: int
    colors: tuple[RGB, ...]
    caption: str
    """e.g. ``"minpos, 3 robots, room-32-32-4"``."""
    video_path: Path
    view: str = "track"
    size_px: int = 512
    """Side of each half; the strip is a quarter of it high."""
    fps: float = 10.0
    frontier_min_size_cells: int = 3
    scene: SceneStyle = SceneStyle()
    panel: MapPanelStyle = MapPanelStyle()


@dataclass(frozen=True)
class FrameState:
    """One moment of the mission, as the video shows it.

    Attributes:
        time_s, coverage: simulated time and team coverage in [0, 1].
        qpos: the physics model's qpos.
        changed_cells: flat indices of the team map's cells whose class changed since the previous state.
        changed_classes: their new classes (int8).
        poses: (N, 3) true (x, y, yaw).
        goals: per robot, its goal (x, y) or None.
        planned: per robot, (M, 2) waypoints still to drive.
        new_trail: per robot, (K, 2) trail points added since the previous state.
        links: pairs of robots whose link is up.
        beams: per robot, its latest sweep (or None).
        decisions: decisions made so far.
    """

    time_s: float
    coverage: float
    qpos: np.ndarray
    changed_cells: np.ndarray
    changed_classes: np.ndarray
    poses: np.ndarray
    goals: tuple[tuple[float, float] | None, ...]
    planned: tuple[np.ndarray, ...]
    new_trail: tuple[np.ndarray, ...]
    links: tuple[tuple[int, int], ...]
    beams: tuple[BeamSet | None, ...]
    decisions: int


@dataclass(frozen=True)
class MissionEnd:
    """The mission's outcome, for the summary picture: a few metric lines and the goals each robot reached."""

    lines: tuple[str, ...]
    reached: tuple[np.ndarray, ...] = field(default_factory=tuple)
    """Per robot, (G, 2) goals it reached."""
    time_limit_s: float = float("nan")
    png_path: Path | None = None
    """Where the summary picture goes (None: nowhere)."""


class FrameComposer:
    """Turns `FrameState`s into video frames, keeping the map, trails and curve between them."""

    def __init__(self, setup: VideoSetup):
        self.setup = setup
        f = setup.frame
        self.classes = np.full(f.shape, UNKNOWN, dtype=np.int8)
        self.trails = [np.zeros((0, 2)) for _ in range(setup.n_robots)]
        self.curve_t: list[float] = []
        self.curve_cov: list[float] = []
        self.last: FrameState | None = None
        extent = (*f.origin_xy_m, *f.size_m)
        self.scene = SceneRenderer(setup.model, extent, setup.view, setup.size_px, setup.n_robots, setup.scene)

    def add(self, state: FrameState) -> np.ndarray:
        """The frame of ``state``: (S + S // 4 rounded to 16, 2 S, 3) uint8."""
        flat = self.classes.reshape(-1)
        flat[state.changed_cells] = state.changed_classes
        self.trails = [np.concatenate([t, np.asarray(n).reshape(-1, 2)]) for t, n in zip(self.trails, state.new_trail)]
        self.curve_t.append(state.time_s)
        self.curve_cov.append(state.coverage)
        self.last = state
        s = self.setup
        left = self.scene.render(state.qpos, list(state.beams))
        right = draw_map_panel(self.classes, s.frame, s.size_px, self._markers(state), self._frontiers(), state.links,
                               [], s.panel)
        strip_h = max(BLOCK_PX, round(s.size_px / 4 / BLOCK_PX) * BLOCK_PX)
        n_links = len(state.links)
        pairs = s.n_robots * (s.n_robots - 1) // 2
        lines = [f"t = {state.time_s:6.1f} s    coverage {100 * state.coverage:5.1f} %",
                 s.caption, f"links up {n_links} of {pairs}    decisions {state.decisions}",
                 f"3D view: {s.view}"]
        strip = draw_strip(2 * s.size_px, strip_h, lines, np.array(self.curve_t), np.array(self.curve_cov),
                           nice_ceiling(max(30.0, 1.05 * state.time_s)), s.panel)
        return np.concatenate([np.concatenate([left, right], axis=1), strip], axis=0)

    def _markers(self, state: FrameState) -> list[RobotMarker]:
        s = self.setup
        return [RobotMarker(xy=(float(p[0]), float(p[1])), yaw=float(p[2]), color=s.colors[i % len(s.colors)],
                            trail_xy=np.concatenate([self.trails[i], p[None, :2]]), goal_xy=state.goals[i],
                            planned_xy=np.asarray(state.planned[i]).reshape(-1, 2))
                for i, p in enumerate(np.asarray(state.poses))]

    def _frontiers(self) -> np.ndarray:
        from mjexplore.mapping.frontiers import ROUGH_GAIN_RAYS, find_frontiers

        fs = find_frontiers(self.classes, self.setup.frame, self.setup.frontier_min_size_cells, n_rays=ROUGH_GAIN_RAYS)
        return np.array([f.centre_xy for f in fs]).reshape(-1, 2)

    def summary(self, end: MissionEnd) -> np.ndarray:
        """The summary picture (see `mjexplore.viz.summary`)."""
        from mjexplore.viz.summary import draw_summary

        state = self.last
        s = self.setup
        return draw_summary(self.classes, s.frame, s.size_px, self._markers(state), end, np.array(self.curve_t),
                            np.array(self.curve_cov), s.panel)

    def close(self) -> None:
        self.scene.close()


def run_worker(setup: VideoSetup, inbox, outbox) -> None:
    """A video process: frames from ``inbox`` (`FrameState`s, then a `MissionEnd` or None to discard) into the
    mp4 (and the summary PNG); puts ``("ok", path)`` or ``("error", one line)`` in ``outbox``."""
    import multiprocessing
    import queue
    import signal

    import cv2

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole process group; the parent decides
    cv2.setNumThreads(1)  # the simulation has the other core
    parent = multiprocessing.parent_process()
    writer = VideoWriter(setup.video_path, fps=setup.fps, threads=1)
    composer = None
    try:
        composer = FrameComposer(setup)
        while True:
            try:
                item = inbox.get(timeout=1.0)
            except queue.Empty:
                if parent is not None and not parent.is_alive():  # killed: nobody will finish or discard us
                    writer.discard()
                    return
                continue
            if item is None:
                writer.discard()
                outbox.put(("discarded", None))
                return
            if isinstance(item, MissionEnd):
                if item.png_path is not None and composer.last is not None:
                    save_png(item.png_path, composer.summary(item))
                outbox.put(("ok", str(writer.close())))
                return
            writer.write(composer.add(item))
    except BaseException as exc:  # noqa: BLE001 - reported to the simulation's process, which raises it
        writer.discard()
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" ({Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
        outbox.put(("error", f"{type(exc).__name__}: {exc}{where}"))
    finally:
        if composer is not None:
            composer.close()
