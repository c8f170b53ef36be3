"""Where the package's bundled files live: package data found with `importlib.resources`, so an installed
wheel finds them from any working directory. The package is installed unzipped (setuptools' default), so each
resource is a real folder that MuJoCo and OpenCV can open by path."""

from importlib.resources import files
from pathlib import Path

PACKAGE_DIR = Path(str(files("mjexplore")))
ASSETS_DIR = PACKAGE_DIR / "world" / "assets"
MAPS_DIR = PACKAGE_DIR / "maps" / "bundled"
CHECKPOINT_DIR = PACKAGE_DIR / "checkpoints"
"""Shipped checkpoints: ``mrsac-{n}robots.pt`` and ``student-v{variant}-{n}robots.pt``, each with a JSON card."""
CONFIGS_DIR = PACKAGE_DIR / "learning" / "configs"
"""Training, distillation and report configs (``smoke.yaml``, ``teacher.yaml``, ...)."""
PROJECT_ROOT = PACKAGE_DIR.parent
"""The source checkout's root (docs, benchmarks); meaningful only in a checkout, not in a wheel."""
