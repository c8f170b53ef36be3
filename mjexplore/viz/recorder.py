"""Records an exploration as a video (the 3D view beside the team-map panel, a strip under them) and a summary
picture, drawing the frames in a second process while the simulation runs."""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import queue
from pathlib import Path

import numpy as np

from mjexplore.errors import MjexploreError
from mjexplore.mapping.cells import UNKNOWN
from mjexplore.mission.runner import Exploration
from mjexplore.viz.frames import FrameComposer, FrameState, MissionEnd, VideoSetup, run_worker
from mjexplore.viz.scene import VIEWS, BeamSet, SceneStyle
from mjexplore.viz.video import VideoWriter, save_png
from mjexplore.world.builder import ROBOT_COLORS

GOAL_REACHED_M = 1.0
"""A goal counts as reached in the summary when its robot was this close to it as it moved on."""
_BACKLOG = 32
"""Frames that may wait for the video process before the simulation waits for it (bounds the memory held)."""


class VideoError(MjexploreError, RuntimeError):
    """The video process failed; the message names what went wrong there."""


@contextlib.contextmanager
def _child_env(**values: str):
    """Environment variables a spawned child starts with (a user's own settings win), restored afterwards."""
    saved = {k: os.environ.get(k) for k in values}
    for k, v in values.items():
        os.environ.setdefault(k, v)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


class ExplorationRecorder:
    """A tick hook that takes a snapshot every ``frame_period_s`` of simulated time for the video.

    Frames: one at the start, then one per period, then the final state when `close` is called. With
    ``background`` (the default) a spawned process draws and encodes them, so the simulation only pays for the
    snapshots; without it they are drawn in this process. A spawned process imports the script that started
    it, so a script that records must keep its work under ``if __name__ == "__main__":``.
    """

    def __init__(self, exp: Exploration, video_path: str | Path, frame_period_s: float = 0.5, fps: float = 10,
                 size_px: int = 512, view: str = "track", background: bool = True,
                 scene: SceneStyle = SceneStyle()):
        if view not in VIEWS:
            raise ValueError(f"view must be one of {', '.join(VIEWS)}, got {view!r}")
        if size_px < 16:
            raise ValueError(f"size_px must be at least 16 (frames have sides in multiples of 16), got {size_px}")
        if not frame_period_s > 0:
            raise ValueError(f"frame_period_s must be positive, got {frame_period_s}")
        self.exp = exp
        self.frame_period_s = frame_period_s
        n = exp.world.n_robots
        self.setup = VideoSetup(
            model=exp.world.physics_model, frame=exp.frame, n_robots=n, colors=ROBOT_COLORS,
            caption=f"{exp.selector.name}, {n} robot{'s' * (n != 1)}, {exp.world.grid.name or 'map'}",
            video_path=Path(video_path), view=view, size_px=size_px - size_px % 16, fps=fps,
            frontier_min_size_cells=exp.config.frontier_min_size_cells, scene=scene)
        self._next_s = 0.0
        self._classes = np.full(exp.frame.shape, UNKNOWN, dtype=np.int8)
        self._trail_sent = [0] * n
        self._goals: list = [None] * n
        self._reached: list[list[tuple[float, float]]] = [[] for _ in range(n)]
        self._proc = None
        self._stopped = False
        self._composer = None
        self._writer = None
        if background:
            ctx = mp.get_context("spawn")  # the parent's threads and GL state stay out of the child
            self._inbox, self._outbox = ctx.Queue(maxsize=_BACKLOG), ctx.Queue()
            self._proc = ctx.Process(target=run_worker, args=(self.setup, self._inbox, self._outbox), daemon=True,
                                     name="mjexplore-video")
            with _child_env(LP_NUM_THREADS="1"):  # Mesa's software renderer: one thread (the sim has the other core)
                self._proc.start()
        else:
            self._composer = FrameComposer(self.setup)
            self._writer = VideoWriter(video_path, fps=fps)
        self.__call__(exp)

    # ------------------------------------------------------------------------------------------ snapshots
    def snapshot(self) -> FrameState:
        """The mission now, with the map cells changed since the previous snapshot."""
        exp = self.exp
        classes = exp.team_map().classes().astype(np.int8)
        changed = np.flatnonzero(classes.reshape(-1) != self._classes.reshape(-1))
        self._classes = classes
        poses = exp.sim.true_poses()
        new_trail = []
        for i, trail in enumerate(exp.trails):
            new_trail.append(np.array(trail[self._trail_sent[i]:], dtype=np.float64).reshape(-1, 2))
            self._trail_sent[i] = len(trail)
        goals, planned = [], []
        for i, nav in enumerate(exp.navigators):
            goal = exp.goals[i]
            xy = None if goal is None else (float(goal.xy[0]), float(goal.xy[1]))
            self._note_goal(i, xy, poses[i])
            goals.append(xy)
            planned.append(np.asarray(nav.controller.path if nav.path is not None else np.zeros((0, 2))).copy())
        beams = tuple(None if s is None else BeamSet(s.endpoints_world().astype(np.float32), np.array(s.hit),
                                                     ROBOT_COLORS[i % len(ROBOT_COLORS)])
                      for i, s in enumerate(exp.sim.scans))
        rnd = exp.comm.last_round
        return FrameState(
            time_s=float(exp.sim.time_s), coverage=float(exp.curve_cov[-1]) if exp.curve_cov else 0.0,
            qpos=np.array(exp.sim.data.qpos), changed_cells=changed.astype(np.int32),
            changed_classes=classes.reshape(-1)[changed], poses=np.array(poses, dtype=np.float64),
            goals=tuple(goals), planned=tuple(planned), new_trail=tuple(new_trail),
            links=tuple(tuple(map(int, p)) for p in (rnd.pairs() if rnd is not None else [])), beams=beams,
            decisions=int(exp.decisions))

    def _note_goal(self, i: int, xy, pose) -> None:
        prev = self._goals[i]
        if prev is not None and prev != xy and np.hypot(pose[0] - prev[0], pose[1] - prev[1]) < GOAL_REACHED_M:
            self._reached[i].append(prev)
        self._goals[i] = xy

    @property
    def next_s(self) -> float:
        """When the next frame is due (the event backend makes it an event, so frames keep their period)."""
        return self._next_s

    def __call__(self, exp: Exploration) -> None:
        if exp.sim.time_s + 1e-9 < self._next_s:
            return
        self._next_s = exp.sim.time_s + self.frame_period_s
        self._send(self.snapshot())

    # ------------------------------------------------------------------------------------------ transport
    def _send(self, item) -> None:
        if self._proc is None:
            if isinstance(item, FrameState):
                self._writer.write(self._composer.add(item))
            return
        self._check_worker()  # a failure shows at the next frame, not when the backlog fills
        while True:
            try:
                self._inbox.put(item, timeout=1.0)
                return
            except queue.Full:
                self._check_worker()

    def _check_worker(self) -> None:
        try:
            status, message = self._outbox.get_nowait()
        except queue.Empty:
            if self._proc.is_alive():
                return
            self._shutdown()
            raise VideoError(f"the video process for {self.setup.video_path} stopped (exit code "
                             f"{self._proc.exitcode})") from None
        if status == "error":
            self._shutdown()
            raise VideoError(f"video {self.setup.video_path}: {message}")

    def _shutdown(self, wait_s: float = 10.0) -> None:
        """End the video process and drop what it did not read (or this process would wait at exit to hand
        frames to a reader that is gone)."""
        if self._stopped:
            return
        self._stopped = True
        self._proc.join(timeout=wait_s)
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(timeout=5)
        self._inbox.cancel_join_thread()
        self._inbox.close()

    def close(self, png_path: str | Path | None = None, end_lines: tuple[str, ...] = ()) -> Path:
        """Add the final frame, finish the mp4, and write the summary picture to ``png_path`` if asked."""
        self._send(self.snapshot())
        exp = self.exp
        poses = exp.sim.true_poses()
        for g, p, reached in zip(self._goals, poses, self._reached):  # a goal held at the end counts when reached
            if g is not None and np.hypot(p[0] - g[0], p[1] - g[1]) < GOAL_REACHED_M:
                reached.append(g)
        end = MissionEnd(lines=tuple(end_lines) or self.default_lines(),
                         reached=tuple(np.array(r, dtype=np.float64).reshape(-1, 2) for r in self._reached),
                         time_limit_s=float(exp.time_limit_s), png_path=None if png_path is None else Path(png_path))
        if self._proc is None:
            if png_path is not None:
                save_png(png_path, self._composer.summary(end))
            self._composer.close()
            return self._writer.close()
        self._send(end)
        return Path(self._wait("ok"))

    def default_lines(self) -> tuple[str, ...]:
        """The summary's figures: outcome, time, coverage, decisions, distance, collisions, links."""
        exp = self.exp
        m = exp.metrics()
        dist = m.get("distance_m") or []
        reason = m.get("termination_reason", "")
        return (
            f"{self.setup.caption}, seed {exp.seed}",
            f"{'completed' if m.get('completed') else 'not completed'} ({reason}) at {m['sim_time_s']:.1f} s",
            f"coverage {100 * m['coverage']:.1f} %   decisions {m['decisions']}",
            f"distance {sum(dist):.0f} m (per robot {', '.join(f'{d:.0f}' for d in dist)})",
            f"collisions {m.get('collisions', 0)}   links tried {m.get('comm_attempts', 0)}, "
            f"failed {m.get('comm_failures', 0)}",
            f"time limit {exp.time_limit_s:.0f} s   backend {exp.config.backend}",
        )

    def _wait(self, want: str):
        while True:
            try:
                status, message = self._outbox.get(timeout=1.0)
            except queue.Empty:
                if not self._proc.is_alive():
                    self._shutdown()
                    raise VideoError(f"the video process for {self.setup.video_path} stopped (exit code "
                                     f"{self._proc.exitcode})") from None
                continue
            self._shutdown()
            if status == "error":
                raise VideoError(f"video {self.setup.video_path}: {message}")
            if status != want:
                raise VideoError(f"video {self.setup.video_path}: the video process answered {status!r}, not {want!r}")
            return message

    def discard(self) -> None:
        """Stop and delete the partial video (at once: after Ctrl-C nobody wants to wait for the backlog)."""
        if self._proc is None:
            self._writer.discard()
            self._composer.close()
            return
        if not self._stopped:
            try:
                self._inbox.put_nowait(None)
            except (queue.Full, ValueError):
                pass
            self._shutdown(wait_s=2.0)  # a worker behind its backlog is terminated
        for part in self.setup.video_path.parent.glob(f".{self.setup.video_path.name}.*.part.mp4"):
            part.unlink(missing_ok=True)  # the writer's temporary file, if the process died holding it
