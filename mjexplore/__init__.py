"""mjexplore: multi-robot collaborative exploration in MuJoCo worlds built from grid maps."""

import os as _os
import sys as _sys

# Offscreen rendering needs a GL backend chosen before mujoco is imported. Without a display, EGL
# (Mesa's software EGL on a CPU machine) works headless; a user's own MUJOCO_GL always wins.
if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY") and _sys.platform.startswith("linux"):
    _os.environ["MUJOCO_GL"] = "egl"
if _os.environ.get("MUJOCO_GL") == "egl":
    _os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

try:
    from importlib.metadata import PackageNotFoundError as _NotFound, version as _version

    __version__ = _version("mjexplore")
except _NotFound:  # a source tree on sys.path without an install
    __version__ = "0.1.0"
