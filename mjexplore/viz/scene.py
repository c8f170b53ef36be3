"""MuJoCo's 3D view of a mission: a camera that keeps the team in frame, shadows, and each robot's LiDAR beams.

The renderer poses a private copy of the physics model from a qpos vector (``mj_kinematics``, no dynamics), so it
can live in another process than the simulation: it needs the model and the states, nothing else.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import cv2
import mujoco
import numpy as np

from mjexplore.world import names

VIEWS = ("track", "orbit", "top")
"""``track``: a perspective camera that follows the team; ``orbit``: the same, circling it; ``top``: the whole
map from above, orthographic, framed as the map panel (the two halves line up pixel for pixel)."""


@dataclass(frozen=True)
class SceneStyle:
    """Camera and drawing choices of the 3D view."""

    elevation_deg: float = -52.0
    """Camera pitch of the track and orbit views (-90 looks straight down)."""
    azimuth_deg: float = 90.0
    """90: the camera looks along +y, so north is up as on the map panel."""
    orbit_deg_per_frame: float = 0.75
    margin_m: float = 4.0
    """Around the team's bounding box, so that every robot's surroundings stay in frame."""
    min_distance_m: float = 7.0
    smoothing: float = 0.2
    """Per frame, the share of the way the camera moves towards its target (1: no smoothing)."""
    beam_every: int = 10
    """Draw every k-th LiDAR beam as a line (360 beams a robot would hide the scene)."""
    hit_every: int = 2
    """Mark every k-th beam's hit point."""
    hit_radius_px: float = 2.0
    """Side of the square hit dots."""
    beam_width_px: float = 1.0
    beam_alpha: float = 0.45
    sky: tuple[float, float, float] = (0.20, 0.20, 0.22)
    """Beyond the floor (the map panel's letterbox colour)."""
    shadows: bool = True
    """MuJoCo's shadow maps, cast by the world's sun (it shines from the north-east, so that shadows fall
    towards a camera looking north instead of hiding behind the walls)."""
    shadow_size_px: int = 2048
    shadow_clip: float = 0.6
    """The sun's shadow frustum as a share of the model's extent: smaller is sharper, 0.5 starts to cut
    the corners of the map."""
    samples: int = 0
    """Multisample anti-aliasing of the offscreen buffer: 4 costs the software renderer 1.5-2x a frame for
    edges that look the same after H.264 (docs/video.md)."""

    def __post_init__(self) -> None:
        from mjexplore.validation import require_int, require_positive, require_within

        require_within(self, "smoothing", 0.0, 1.0, low_open=True)
        require_int(self, "beam_every", "hit_every", minimum=1)
        require_int(self, "shadow_size_px", minimum=64)
        require_int(self, "samples", minimum=0)
        require_positive(self, "min_distance_m", "beam_width_px", "hit_radius_px", "shadow_clip")


@dataclass(frozen=True)
class BeamSet:
    """One robot's latest sweep as drawn: world (x, y) beam ends, which of them hit something, and its colour."""

    ends_xy: np.ndarray
    """(B, 2) float32."""
    hit: np.ndarray
    """(B,) bool."""
    color: tuple[float, float, float]


class SceneRenderer:
    """Offscreen frames (EGL without a display) of a world model posed from qpos vectors.

    Args:
        model: the world's physics model (`World.physics_model`); the renderer changes its own copy's lights.
        map_extent: (x0, y0, width, height) of the map in metres, which the top view frames exactly.
        view: one of `VIEWS`.
        size_px: side of the square frame; a multiple of 16.
        n_robots: robots in the model (named as `mjexplore.world.names` does).
    """

    def __init__(self, model: mujoco.MjModel, map_extent: tuple[float, float, float, float], view: str,
                 size_px: int, n_robots: int, style: SceneStyle = SceneStyle()):
        if view not in VIEWS:
            raise ValueError(f"view must be one of {', '.join(VIEWS)}, got {view!r}")
        self.view, self.style, self.n_robots = view, style, n_robots
        self.model = model = _render_copy(model, style, size_px)
        self.data = mujoco.MjData(model)
        x0, y0, w, h = map_extent
        self._extent = max(w, h)
        self._bases = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, names.robot_prefix(i) + names.BASE_BODY)
                       for i in range(n_robots)]
        self._lidar_sites = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, names.robot_prefix(i) + names.LIDAR_SITE)
                             for i in range(n_robots)]
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        if view == "top":
            self.camera.orthographic = 1
            self.camera.elevation, self.camera.azimuth = -90.0, 90.0
            self.camera.lookat[:] = [x0 + w / 2, y0 + h / 2, 0.0]
            # An orthographic view spans distance * tan(fovy / 2) either side of the centre, as a perspective
            # one does at the look-at point.
            self.camera.distance = self._extent / 2 / np.tan(np.radians(model.vis.global_.fovy) / 2)
        else:
            self.camera.elevation, self.camera.azimuth = style.elevation_deg, style.azimuth_deg
        self._target: tuple[np.ndarray, float] | None = None
        self._frames = 0
        self._renderer = mujoco.Renderer(model, height=size_px, width=size_px)
        self._option = mujoco.MjvOption()
        self._sky = np.round(255 * np.asarray(style.sky)).astype(np.uint8)

    def _aim(self) -> None:
        """Move the track/orbit camera a step towards framing every robot."""
        s = self.style
        xy = self.data.xpos[self._bases, :2]
        lo, hi = xy.min(axis=0) - s.margin_m, xy.max(axis=0) + s.margin_m
        half = 0.5 * float(np.max(hi - lo))
        fovy = np.radians(self.model.vis.global_.fovy)
        distance = float(np.clip(half / np.tan(fovy / 2), s.min_distance_m, 1.1 * self._extent))
        centre = (lo + hi) / 2
        if self._target is None:
            self._target = (centre, distance)
        else:
            c0, d0 = self._target
            self._target = (c0 + s.smoothing * (centre - c0), d0 + s.smoothing * (distance - d0))
        c, d = self._target
        self.camera.lookat[:] = [c[0], c[1], 0.0]
        self.camera.distance = d
        if self.view == "orbit":
            self.camera.azimuth = s.azimuth_deg + s.orbit_deg_per_frame * self._frames

    def render(self, qpos: np.ndarray, beams: list[BeamSet | None] = ()) -> np.ndarray:
        """(S, S, 3) uint8 RGB frame of the robots at ``qpos`` with their beams drawn."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)  # the lights follow their bodies (and shadows their lights)
        if self.view != "top":
            self._aim()
        self._frames += 1
        self._renderer.update_scene(self.data, camera=self.camera, scene_option=self._option)
        img = self._renderer.render().copy()
        if self.view != "top":  # no skybox: the sky beyond the floor comes out black
            img[(img == 0).all(axis=-1)] = self._sky
        drawn = [(i, b) for i, b in enumerate(beams) if b is not None and i < self.n_robots]
        if drawn:
            self._draw_beams(img, drawn)
        return img

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Image (u, v) of world points (K, 3) as the last frame's camera sees them, and which lie in front of it.

        The beams are drawn onto the image rather than added to the scene: a few hundred line and box geoms a
        robot cost the software renderer several times the rest of the frame (docs/video.md). Walls do not
        hide them.
        """
        cam = self._renderer.scene.camera[0]
        pos, fwd, up = (np.array(cam.pos, dtype=np.float64), np.array(cam.forward, dtype=np.float64),
                        np.array(cam.up, dtype=np.float64))
        right = np.cross(fwd, up)
        v = np.asarray(points, dtype=np.float64) - pos
        xc, yc, zc = v @ right, v @ up, v @ fwd
        if cam.orthographic:
            xn, yn, front = xc, yc, np.ones(len(v), dtype=bool)
        else:
            front = zc > cam.frustum_near
            z = np.where(front, zc, np.inf)
            xn, yn = xc * cam.frustum_near / z, yc * cam.frustum_near / z
        h, w = self._renderer.height, self._renderer.width
        half_w = (cam.frustum_top - cam.frustum_bottom) / 2 * w / h  # the renderer widens the frustum to the aspect
        u = (xn - (cam.frustum_center - half_w)) / (2 * half_w) * w
        vv = (cam.frustum_top - yn) / (cam.frustum_top - cam.frustum_bottom) * h
        return np.stack([u, vv], axis=1), front

    def _draw_beams(self, img: np.ndarray, beams: list[tuple[int, BeamSet]]) -> None:
        """Every k-th beam as a translucent line, and hit points as 2 px dots, in each robot's colour."""
        s = self.style
        lines = img.copy()
        dots = []
        h, w = img.shape[:2]
        for i, beam in beams:
            origin = self.data.site_xpos[self._lidar_sites[i]].astype(np.float64)
            ends = np.asarray(beam.ends_xy, dtype=np.float64).reshape(-1, 2)
            pts = np.concatenate([origin[None], np.column_stack([ends, np.full(len(ends), origin[2])])])
            uv, front = self.project(pts)
            if not front[0]:
                continue
            color = tuple(int(round(255 * c)) for c in beam.color)
            fixed = np.round((uv[1:] - 0.5) * 16).astype(np.int64)  # cv2 fixed point (4 bits), pixel centres
            o = tuple(np.round((uv[0] - 0.5) * 16).astype(np.int64))
            for k in range(0, len(ends), s.beam_every):
                if front[k + 1]:
                    cv2.line(lines, o, tuple(fixed[k]), color, max(1, round(s.beam_width_px)), cv2.LINE_AA, 4)
            keep = np.zeros(len(ends), dtype=bool)
            keep[:: s.hit_every] = True
            keep &= np.asarray(beam.hit, dtype=bool) & front[1:]
            dots.append((np.floor(uv[1:][keep]).astype(np.int64), np.array(color, dtype=np.uint8)))
        cv2.addWeighted(lines, s.beam_alpha, img, 1.0 - s.beam_alpha, 0.0, dst=img)
        r = max(1, round(s.hit_radius_px))
        for uv, color in dots:  # square dots stamped in place: hundreds of anti-aliased circles cost milliseconds
            for du in range(-r // 2, r - r // 2):
                for dv in range(-r // 2, r - r // 2):
                    u, v = uv[:, 0] + du, uv[:, 1] + dv
                    ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
                    img[v[ok], u[ok]] = color

    def close(self) -> None:
        self._renderer.close()


def _render_copy(model: mujoco.MjModel, style: SceneStyle, size_px: int) -> mujoco.MjModel:
    """A copy of ``model`` with shadow-casting lights and an offscreen buffer of the frame's size."""
    m = copy.copy(model)
    m.light_castshadow[:] = style.shadows
    m.vis.quality.shadowsize = style.shadow_size_px
    m.vis.map.shadowclip = style.shadow_clip
    m.vis.quality.offsamples = style.samples
    m.vis.global_.offwidth = max(m.vis.global_.offwidth, size_px)
    m.vis.global_.offheight = max(m.vis.global_.offheight, size_px)
    return m
