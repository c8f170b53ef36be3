"""The strip under a video frame: the caption, a legend of the map panel, and the coverage curve so far.

Text lives here rather than on the map, where it used to hide robots. Drawn with OpenCV on RGB images; sizes
are pixels of a 1024 px wide strip and scale with its width.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from mjexplore.viz.video import RGB, MapPanelStyle, rgb255

_REFERENCE_WIDTH_PX = 1024
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_AA = cv2.LINE_AA


def put_text(img: np.ndarray, s: str, xy: tuple[int, int], scale: float, color: RGB, thick: int = 1) -> None:
    """Anti-aliased Hershey text (ASCII only) with its baseline at ``xy``."""
    cv2.putText(img, s, (int(xy[0]), int(xy[1])), _FONT, scale, rgb255(color), thick, _AA)


def nice_ceiling(x: float) -> float:
    """The smallest of 1, 2, 2.5, 5 times a power of ten that is >= x (axis ends that read well)."""
    if not x > 0:
        return 1.0
    p = 10.0 ** np.floor(np.log10(x))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if m * p >= x - 1e-9:
            return m * p
    return 10.0 * p


def draw_curve(img: np.ndarray, box: tuple[int, int, int, int], t: np.ndarray, y: np.ndarray, t_max: float,
               style: MapPanelStyle, k: float, title: str = "coverage (%)", color: RGB = (0.35, 0.75, 1.0),
               marks: Sequence[tuple[float, RGB]] = ()) -> None:
    """A line plot of ``y`` in [0, 1] against ``t`` (s) in ``box`` = (x, y, w, h) of ``img``, axes from 0 to
    ``t_max`` and 0 to 100 %, with tick labels; ``marks`` are vertical lines at given times."""
    x0, y0, w, h = box
    scale = 0.42 * k
    left, bottom, top = round(34 * k), round(20 * k), round(18 * k)
    px0, py0, pw, ph = x0 + left, y0 + top, max(1, w - left - round(8 * k)), max(1, h - top - bottom)
    fg = rgb255(style.text)
    grid = rgb255((0.45, 0.45, 0.47))
    put_text(img, title, (x0 + left, y0 + round(13 * k)), scale, style.text)
    for frac in (0.0, 0.5, 1.0):
        yy = round(py0 + ph * (1 - frac))
        cv2.line(img, (px0, yy), (px0 + pw, yy), grid, 1, _AA)
        put_text(img, f"{round(100 * frac)}", (x0 + round(4 * k), yy + round(4 * k)), scale, style.text)
    for frac in (0.0, 0.5, 1.0):
        xx = round(px0 + pw * frac)
        cv2.line(img, (xx, py0 + ph), (xx, py0 + ph + round(3 * k)), fg, 1, _AA)
        label = f"{t_max * frac:g} s" if frac == 1.0 else f"{t_max * frac:g}"
        (tw, _), _ = cv2.getTextSize(label, _FONT, scale, 1)
        put_text(img, label, (min(xx - tw // 2, x0 + w - tw), py0 + ph + round(15 * k)), scale, style.text)
    for tm, c in marks:
        xx = round(px0 + pw * min(1.0, tm / t_max))
        cv2.line(img, (xx, py0), (xx, py0 + ph), rgb255(c), max(1, round(k)), _AA)
    t, y = np.asarray(t, dtype=np.float64), np.asarray(y, dtype=np.float64)
    if len(t) >= 2:
        u = px0 + pw * np.clip(t / t_max, 0, 1)
        v = py0 + ph * (1 - np.clip(y, 0, 1))
        pts = np.round(np.stack([u, v], axis=1) * 16).astype(np.int32)
        cv2.polylines(img, [pts], False, rgb255(color), max(1, round(2 * k)), _AA, 4)


def legend_entries(style: MapPanelStyle) -> list[tuple[str, str, RGB]]:
    """(kind, label, colour) of what the map panel draws, in drawing order."""
    return [("cell", "free", style.free), ("cell", "wall", style.occupied), ("cell", "unknown", style.unknown),
            ("dot", "frontier", style.frontier), ("line", "link up", style.link), ("ring", "goal", (0.9, 0.9, 0.9)),
            ("trail", "trail / path", (0.9, 0.9, 0.9)), ("beam", "LiDAR (3D)", (0.9, 0.9, 0.9))]


def draw_legend(img: np.ndarray, box: tuple[int, int, int, int], style: MapPanelStyle, k: float) -> None:
    """The map panel's symbols with their names, in two columns."""
    x0, y0, w, h = box
    entries = legend_entries(style)
    rows = (len(entries) + 1) // 2
    row_h = h / rows
    col_w = w / 2
    scale = 0.42 * k
    sw = round(14 * k)
    for n, (kind, label, color) in enumerate(entries):
        cx = round(x0 + (n // rows) * col_w)
        cy = round(y0 + (n % rows) * row_h + row_h / 2)
        c = rgb255(color)
        if kind == "cell":
            cv2.rectangle(img, (cx, cy - sw // 2), (cx + sw, cy + sw // 2), c, -1)
            cv2.rectangle(img, (cx, cy - sw // 2), (cx + sw, cy + sw // 2), rgb255((0.6, 0.6, 0.6)), 1)
        elif kind == "dot":
            cv2.circle(img, (cx + sw // 2, cy), max(2, round(3 * k)), c, -1, _AA)
        elif kind == "line":
            cv2.line(img, (cx, cy), (cx + sw, cy), c, max(1, round(2 * k)), _AA)
        elif kind == "ring":
            cv2.circle(img, (cx + sw // 2, cy), max(3, round(6 * k)), c, max(1, round(2 * k)), _AA)
        elif kind == "trail":
            cv2.line(img, (cx, cy + 3), (cx + sw, cy - 3), c, max(2, round(3 * k)), _AA)
        else:  # beams fanning from a dot
            for a in (-0.5, 0.0, 0.5):
                cv2.line(img, (cx, cy), (cx + sw, round(cy + a * sw)), c, 1, _AA)
        put_text(img, label, (cx + sw + round(6 * k), cy + round(5 * k)), scale, style.text)


def draw_strip(width: int, height: int, lines: Sequence[str], curve_t: np.ndarray, curve_cov: np.ndarray,
               t_max: float, style: MapPanelStyle = MapPanelStyle()) -> np.ndarray:
    """(height, width, 3) uint8: caption lines on the left, the legend in the middle, the coverage curve right."""
    img = np.empty((height, width, 3), dtype=np.uint8)
    img[:] = rgb255(style.background)
    k = width / _REFERENCE_WIDTH_PX
    pad = round(10 * k)
    text_w, legend_w = round(0.30 * width), round(0.30 * width)
    scale = 0.5 * k
    line_h = (height - 2 * pad) / max(1, len(lines))
    for i, s in enumerate(lines):
        put_text(img, s, (pad, round(pad + line_h * (i + 0.72))), scale, style.text, max(1, round(k)))
    draw_legend(img, (text_w + pad, pad, legend_w - 2 * pad, height - 2 * pad), style, k)
    x = text_w + legend_w
    draw_curve(img, (x, pad // 2, width - x - pad // 2, height - pad), curve_t, curve_cov, t_max, style, k)
    return img
