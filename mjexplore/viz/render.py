"""Headless offscreen renders of a world: MuJoCo's 3D view from the top-down camera."""

from __future__ import annotations

import mujoco
import numpy as np

from mjexplore.world import names
from mjexplore.world.builder import World


class TopDownRenderer:
    """Renders frames from the world's top-down camera (EGL offscreen without a display).

    It draws ``World.physics_model`` (the model both backends' MjData belong to; no beam sites to hide).
    Creating the GL context costs about a second on a CPU machine, so keep one renderer per run.
    """

    def __init__(self, world: World, size_px: int = 640):
        side = min(size_px, world.config.render_size_px)
        side -= side % 16  # H.264 encoders want sides that are multiples of 16
        self.world = world
        self._renderer = mujoco.Renderer(world.physics_model, height=side, width=side)
        self._camera = mujoco.mj_name2id(world.physics_model, mujoco.mjtObj.mjOBJ_CAMERA, names.TOPDOWN_CAMERA)
        self._option = mujoco.MjvOption()

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """(S, S, 3) uint8 RGB frame of the current state."""
        self._renderer.update_scene(data, camera=self._camera, scene_option=self._option)
        return self._renderer.render().copy()

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> "TopDownRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
