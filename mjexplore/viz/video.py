"""Exploration videos: a 2D panel of the team's map beside MuJoCo's 3D top-down view, written as H.264 mp4.

The panel is drawn with OpenCV primitives on an RGB image (cv2 does not care about channel order, so colours
are given in RGB). Every world point reaches the image through `world_to_panel_px`, which reads the map's
cell <-> world convention off its `GridMap` frame instead of restating it.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from mjexplore.fileio import DEFAULT_FILE_MODE, atomic_write_png
from mjexplore.mapping.cells import FREE, OCCUPIED, UNKNOWN
from mjexplore.maps.grid import GridMap

RGB = tuple[float, float, float]
"""A colour as (r, g, b) floats in [0, 1], like `mjexplore.world.builder.ROBOT_COLORS`."""

BLOCK_PX = 16
"""H.264 encodes 16x16 macroblocks; frames whose sides are multiples of it need no rescaling."""

_REFERENCE_PANEL_PX = 512
_SHIFT = 4  # cv2 fixed-point bits: sub-pixel positions for anti-aliased primitives
_ONE = 1 << _SHIFT


@dataclass(frozen=True)
class MapPanelStyle:
    """Colours and sizes of the map panel.

    Sizes are in pixels of a 512 px panel and scale with the panel's side, so a video looks the same at any
    resolution (text stops shrinking below 384 px, where it would become unreadable).
    """

    unknown: RGB = (0.50, 0.50, 0.50)
    free: RGB = (0.96, 0.96, 0.94)
    occupied: RGB = (0.10, 0.10, 0.10)
    background: RGB = (0.20, 0.20, 0.22)
    """Letterbox around a map that is not square."""
    frontier: RGB = (0.90, 0.10, 0.10)
    link: RGB = (0.15, 0.80, 0.25)
    """Live communication links between robots."""
    outline: RGB = (0.05, 0.05, 0.05)
    """Rim of the robot discs and their heading ticks, so that they stand out on free and on unknown cells."""
    text: RGB = (1.0, 1.0, 1.0)
    text_box: RGB = (0.0, 0.0, 0.0)
    text_box_alpha: float = 0.55
    robot_radius_px: float = 7.0
    frontier_radius_px: float = 3.0
    goal_radius_px: float = 7.0
    trail_px: float = 3.0
    trail_alpha: float = 0.45
    """Opacity of the trails, so the path driven stays apart from the (opaque, thin) path planned."""
    line_px: float = 1.0
    """Goal lines, planned paths and comm links."""
    font_scale: float = 0.5
    """Of cv2.FONT_HERSHEY_SIMPLEX, which draws ASCII only (other characters come out as '?')."""


@dataclass(frozen=True)
class RobotMarker:
    """What the panel shows of one robot.

    Attributes:
        xy: world (x, y) in metres.
        yaw: heading in radians, counter-clockwise from +x.
        color: (r, g, b) floats in [0, 1].
        trail_xy: (K, 2) world points of the path driven so far, oldest first.
        goal_xy: world (x, y) of the current goal, or None.
        planned_xy: (M, 2) waypoints of the planned path to the goal; empty draws a straight line instead.
    """

    xy: tuple[float, float]
    yaw: float
    color: RGB
    trail_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    goal_xy: tuple[float, float] | None = None
    planned_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))


def _fit(shape: tuple[int, int], size_px: int) -> tuple[int, int, int, int]:
    """(width, height, x offset, y offset) in pixels of an (H, W) map scaled into a square panel."""
    h, w = shape
    scale = min(size_px / w, size_px / h)
    dst_w = min(size_px, max(1, round(w * scale)))
    dst_h = min(size_px, max(1, round(h * scale)))
    return dst_w, dst_h, (size_px - dst_w) // 2, (size_px - dst_h) // 2


def world_to_panel_px(xy: np.ndarray, frame: GridMap, size_px: int) -> np.ndarray:
    """Image coordinates of world points in a `draw_map_panel` image of side ``size_px``.

    Pixel ``(u, v)`` = (column, row) of the image covers ``[u, u + 1) x [v, v + 1)``, so ``np.floor`` of the
    result indexes the pixel a point falls in. The affine cell <-> world map is read off
    ``frame.cell_to_world``; in fractional cells it is ``col = (x - x0) / cell``, ``row = H - (y - y0) / cell``,
    whose floor is ``frame.world_to_cell``.

    Args:
        xy: (..., 2) world points in metres.

    Returns:
        (..., 2) float64 (u, v).
    """
    xy = np.asarray(xy, dtype=np.float64)
    x00, y00 = frame.cell_to_world(0, 0)  # centre of the top-left cell
    x11, y11 = frame.cell_to_world(1, 1)
    col = (xy[..., 0] - x00) / (x11 - x00) + 0.5  # + 0.5: from cell centres to cell edges
    row = (xy[..., 1] - y00) / (y11 - y00) + 0.5
    dst_w, dst_h, off_x, off_y = _fit(frame.shape, size_px)
    return np.stack([off_x + col * (dst_w / frame.width), off_y + row * (dst_h / frame.height)], axis=-1)


def _fixed(uv: np.ndarray) -> np.ndarray:
    """cv2 fixed-point int32 points (pixel centres at integers) of image coordinates; non-finite rows dropped."""
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    uv = uv[np.isfinite(uv).all(axis=1)]
    return np.round((uv - 0.5) * _ONE).astype(np.int32)


def rgb255(color: RGB) -> tuple[int, int, int]:
    """A [0, 1] colour as 0-255 integers, for OpenCV."""
    return tuple(int(round(255 * min(1.0, max(0.0, float(c))))) for c in color)  # type: ignore[return-value]


def _map_image(classes: np.ndarray, size_px: int, style: MapPanelStyle) -> np.ndarray:
    """The classes as colours, scaled to fit and letterboxed, (size_px, size_px, 3) uint8."""
    dst_w, dst_h, off_x, off_y = _fit(classes.shape, size_px)
    labels = cv2.resize(classes.astype(np.uint8), (dst_w, dst_h), interpolation=cv2.INTER_NEAREST_EXACT)
    if dst_w < classes.shape[1] or dst_h < classes.shape[0]:
        # Shrinking drops most one-cell walls under nearest sampling; keep every pixel that touches a wall.
        walls = (classes == OCCUPIED).astype(np.uint8) * 255  # x 255: area means of a few wall cells stay > 0
        labels[cv2.resize(walls, (dst_w, dst_h), interpolation=cv2.INTER_AREA) > 0] = OCCUPIED
    palette = np.zeros((3, 3), dtype=np.uint8)
    for label, color in ((UNKNOWN, style.unknown), (FREE, style.free), (OCCUPIED, style.occupied)):
        palette[label] = rgb255(color)
    img = np.empty((size_px, size_px, 3), dtype=np.uint8)
    img[:] = rgb255(style.background)
    img[off_y : off_y + dst_h, off_x : off_x + dst_w] = palette[labels]
    return img


def _draw_text_box(img: np.ndarray, lines: Sequence[str], style: MapPanelStyle, k: float) -> None:
    if not lines:
        return
    font, scale = cv2.FONT_HERSHEY_SIMPLEX, style.font_scale * k
    thick = max(1, round(k))
    sizes = [cv2.getTextSize(line, font, scale, thick) for line in lines]
    line_h = max(h + base for (_, h), base in sizes) + max(2, round(4 * k))
    pad = max(3, round(6 * k))
    box_w = min(img.shape[1], max(w for (w, _), _ in sizes) + 2 * pad)
    box_h = min(img.shape[0], line_h * len(lines) + pad)
    roi = img[:box_h, :box_w]
    box = np.array(rgb255(style.text_box), dtype=np.float32)
    roi[:] = np.round(roi * (1.0 - style.text_box_alpha) + box * style.text_box_alpha).astype(np.uint8)
    for i, (line, ((_, h), _)) in enumerate(zip(lines, sizes)):
        cv2.putText(img, line, (pad, pad + i * line_h + h), font, scale, rgb255(style.text), thick, cv2.LINE_AA)


def draw_map_panel(
    classes: np.ndarray,
    frame: GridMap,
    size_px: int,
    robots: Sequence[RobotMarker],
    frontiers_xy: np.ndarray,
    links: Sequence[tuple[int, int]],
    lines: Sequence[str],
    style: MapPanelStyle = MapPanelStyle(),
) -> np.ndarray:
    """A square picture of a team's map: cells, frontiers, robots with trails and goals, comm links, a caption.

    Map row 0 is the image's top (the map's max y), as in `GridMap`. Layers from bottom to top: cells, trails,
    planned paths / goal lines, comm links, frontier centres, goals, robots, caption.

    Args:
        classes: (H, W) int of `UNKNOWN`, `FREE`, `OCCUPIED` (`OccupancyMap.classes()`).
        frame: the map's `GridMap` frame (`OccupancyMap.frame`), of shape (H, W).
        size_px: side of the square image.
        robots: one marker per robot; ``links`` index into it.
        frontiers_xy: (F, 2) world points, e.g. the frontiers' ``centre_xy``.
        links: pairs (i, j) of robots that can talk now.
        lines: caption lines printed top-left, e.g. ``"t = 123.4 s"``.
        style: colours and sizes.

    Returns:
        (size_px, size_px, 3) uint8 RGB.

    Raises:
        ValueError: ``classes`` does not match the frame, holds other values, or a link names a missing robot.
    """
    classes = np.asarray(classes)
    if classes.shape != frame.shape:
        raise ValueError(f"classes have shape {classes.shape}, the frame {frame.shape}; pass the map's own frame")
    if classes.size and (classes.min() < min(UNKNOWN, FREE, OCCUPIED) or classes.max() > max(UNKNOWN, FREE, OCCUPIED)):
        raise ValueError(f"classes must be UNKNOWN/FREE/OCCUPIED ({UNKNOWN}/{FREE}/{OCCUPIED}), "
                         f"got values in [{classes.min()}, {classes.max()}]")
    if size_px < 1:
        raise ValueError(f"size_px must be positive, got {size_px}")
    for i, j in links:
        if not (0 <= i < len(robots) and 0 <= j < len(robots)):
            raise ValueError(f"link ({i}, {j}) names a robot outside 0..{len(robots) - 1}")

    img = _map_image(classes, size_px, style)
    k = size_px / _REFERENCE_PANEL_PX
    px = lambda length: max(1, round(length * k))  # noqa: E731 - line thickness in whole pixels
    radius = lambda length: max(_ONE, round(length * k * _ONE))  # noqa: E731 - fixed-point radius
    aa = cv2.LINE_AA

    def to_px(xy) -> np.ndarray:
        return _fixed(world_to_panel_px(np.asarray(xy, dtype=np.float64).reshape(-1, 2), frame, size_px))

    centres = [to_px(r.xy) for r in robots]
    colours = [rgb255(r.color) for r in robots]
    trails = [(to_px(r.trail_xy), c) for r, c in zip(robots, colours)]
    if any(len(t) > 1 for t, _ in trails):
        drawn = img.copy()
        for t, c in trails:
            cv2.polylines(drawn, [t], False, c, px(style.trail_px), aa, _SHIFT)
        cv2.addWeighted(drawn, style.trail_alpha, img, 1.0 - style.trail_alpha, 0.0, dst=img)
    goals = [to_px(r.goal_xy) if r.goal_xy is not None else np.zeros((0, 2), np.int32) for r in robots]
    for r, p, g, c in zip(robots, centres, goals, colours):
        if len(p) and len(g):
            cv2.polylines(img, [np.concatenate([p, to_px(r.planned_xy), g])], False, c, px(style.line_px), aa, _SHIFT)
    for i, j in links:
        if len(centres[i]) and len(centres[j]):
            cv2.line(img, tuple(centres[i][0]), tuple(centres[j][0]), rgb255(style.link), px(2 * style.line_px),
                     aa, _SHIFT)
    frontier_colour, frontier_r = rgb255(style.frontier), radius(style.frontier_radius_px)
    for f in to_px(frontiers_xy):
        cv2.circle(img, tuple(f), frontier_r, frontier_colour, -1, aa, _SHIFT)
    outline = rgb255(style.outline)
    for g, c in zip(goals, colours):  # a ring with a centre dot, rimmed in the outline colour
        if len(g):
            ring, dot = radius(style.goal_radius_px), radius(style.goal_radius_px / 3)
            cv2.circle(img, tuple(g[0]), ring, outline, px(4 * style.line_px), aa, _SHIFT)
            cv2.circle(img, tuple(g[0]), ring, c, px(2 * style.line_px), aa, _SHIFT)
            cv2.circle(img, tuple(g[0]), dot + _ONE, outline, -1, aa, _SHIFT)
            cv2.circle(img, tuple(g[0]), dot, c, -1, aa, _SHIFT)
    for r, p, c in zip(robots, centres, colours):
        if not len(p):
            continue
        rim = radius(style.robot_radius_px + 1.5)
        tip = p[0] + np.round(1.8 * rim * np.array([np.cos(r.yaw), -np.sin(r.yaw)])).astype(np.int32)
        cv2.line(img, tuple(p[0]), tuple(tip), outline, px(2.5), aa, _SHIFT)
        cv2.circle(img, tuple(p[0]), rim, outline, -1, aa, _SHIFT)
        cv2.circle(img, tuple(p[0]), radius(style.robot_radius_px), c, -1, aa, _SHIFT)
    _draw_text_box(img, lines, style, max(k, 0.75))  # smaller Hershey text is unreadable
    return img


def pad_to_block(rgb: np.ndarray, block_px: int = BLOCK_PX) -> np.ndarray:
    """``rgb`` with black rows and columns added at the bottom and right up to multiples of ``block_px``."""
    h, w = rgb.shape[:2]
    return cv2.copyMakeBorder(rgb, 0, -h % block_px, 0, -w % block_px, cv2.BORDER_CONSTANT, value=(0, 0, 0))


def compose_side_by_side(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Two (H, W, 3) uint8 images at the taller one's height, left beside right, sides padded to multiples of 16."""
    height = max(left.shape[0], right.shape[0])

    def at_height(img: np.ndarray) -> np.ndarray:
        if img.shape[0] == height:
            return img
        width = max(1, round(img.shape[1] * height / img.shape[0]))
        return cv2.resize(img, (width, height), interpolation=cv2.INTER_LINEAR)

    return pad_to_block(np.concatenate([at_height(left), at_height(right)], axis=1))


def save_png(path: str | Path, rgb: np.ndarray) -> Path:
    """Write an (H, W, 3) uint8 RGB image as PNG, atomically."""
    return atomic_write_png(path, rgb)


class VideoWriter:
    """An H.264 mp4 (yuv420p, browsers play it) written frame by frame, published only when complete.

    Frames go to a hidden temporary file beside ``path``; `close` renames it into place, so an interrupted run
    never leaves a truncated video under the final name. Leaving a ``with`` block by an exception discards it.

    Attributes:
        path: where the finished video goes.
        fps: frames per second.
        frames: number of frames written so far.
        frame_shape: (H, W, 3) of the first frame, None before it.
    """

    def __init__(self, path: str | Path, fps: float = 10, threads: int = 0, preset: str = "veryfast"):
        if not fps > 0:
            raise ValueError(f"fps must be positive, got {fps}")
        self.path = Path(path)
        self.fps = fps
        self.threads = threads
        """Encoder threads (0: ffmpeg's choice); 1 keeps a video made beside a simulation on one core."""
        self.preset = preset
        """libx264's speed preset, at the same quality setting (CRF 23): "veryfast" rather than the default
        "medium", whose extra effort buys little on these flat, synthetic frames (docs/video.md)."""
        self.frames = 0
        self.frame_shape: tuple[int, int, int] | None = None
        self._tmp: Path | None = None
        self._writer = None
        self._closed = False

    def write(self, frame_rgb: np.ndarray) -> None:
        """Append one (H, W, 3) uint8 RGB frame; H and W must be multiples of 16 (see `pad_to_block`).

        Raises:
            ValueError: wrong dtype or shape, or a size different from the first frame's.
        """
        if self._closed:
            raise ValueError(f"video {self.path} is already closed")
        frame = np.asarray(frame_rgb)
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(f"frames must be (H, W, 3) uint8 RGB, got {frame.dtype} of shape {frame.shape}")
        if self.frame_shape is None:
            if frame.shape[0] % BLOCK_PX or frame.shape[1] % BLOCK_PX:
                raise ValueError(f"frame sides must be multiples of {BLOCK_PX} for H.264, got {frame.shape[:2]}; "
                                 "pad with mjexplore.viz.video.pad_to_block or compose_side_by_side")
            self._open()
            self.frame_shape = frame.shape  # type: ignore[assignment]
        elif frame.shape != self.frame_shape:
            raise ValueError(f"frame {self.frames} has shape {frame.shape}, the first frame {self.frame_shape}; "
                             "every frame of a video must have the same size")
        self._writer.append_data(np.ascontiguousarray(frame))
        self.frames += 1

    def _open(self) -> None:
        import imageio.v2 as imageio

        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.name}.", suffix=".part.mp4")
        os.fchmod(fd, DEFAULT_FILE_MODE)
        os.close(fd)
        self._tmp = Path(tmp)
        self._writer = imageio.get_writer(
            tmp, format="FFMPEG", mode="I", fps=self.fps, codec="libx264", pixelformat="yuv420p",
            macro_block_size=BLOCK_PX, ffmpeg_log_level="error", output_params=["-movflags", "+faststart", "-preset", self.preset,
                           *(["-threads", str(self.threads)] if self.threads else [])],
        )

    def close(self) -> Path:
        """Finish the video and move it to ``path``.

        Raises:
            ValueError: no frame was written (an mp4 needs at least one).
        """
        if self._closed:
            return self.path
        if self.frames == 0:
            self.discard()
            raise ValueError(f"no frames were written; nothing saved to {self.path}")
        try:
            self._writer.close()
            with open(self._tmp, "rb") as f:
                os.fsync(f.fileno())
            os.replace(self._tmp, self.path)
        except BaseException:
            self.discard()
            raise
        self._closed = True
        return self.path

    def discard(self) -> None:
        """Stop writing and delete the partial video; nothing appears at ``path``."""
        self._closed = True
        if self._writer is not None:
            try:
                self._writer.close()
            except Exception:  # the encoder may be what failed; the file goes anyway
                pass
            self._writer = None
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> "VideoWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.discard()
