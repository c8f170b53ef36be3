"""Where the project's bundled files live (relative to the package, never to the working directory)."""

from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[1]
ASSETS_DIR = PROJECT_ROOT / "assets"
MAPS_DIR = PROJECT_ROOT / "maps"
