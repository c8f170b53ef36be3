"""What an installed package holds and needs: package data in the wheel, a classic exploration without torch."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import mjexplore
from mjexplore.app.cli import main
from mjexplore.paths import ASSETS_DIR, CHECKPOINT_DIR, MAPS_DIR

ROOT = Path(__file__).resolve().parents[1]


def test_bundled_files_are_package_data():
    package = Path(mjexplore.__file__).parent
    for folder in (MAPS_DIR, ASSETS_DIR, CHECKPOINT_DIR):
        assert folder.is_dir() and package in folder.parents
    assert (MAPS_DIR / "room-32-32-4.map").is_file() and (MAPS_DIR / "tiny" / "room5.txt").is_file()
    assert (ASSETS_DIR / "diffdrive.xml").is_file()
    assert (CHECKPOINT_DIR / "student-v6-3robots.pt").is_file()


@pytest.mark.slow
def test_wheel_holds_the_data_and_the_training_code_inside_the_package(tmp_path):
    out = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
                          "-w", str(tmp_path), str(ROOT)], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    (wheel,) = tmp_path.glob("mjexplore-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for f in ("mjexplore/maps/bundled/room-32-32-4.map", "mjexplore/maps/bundled/tiny/room5.txt",
              "mjexplore/world/assets/diffdrive.xml", "mjexplore/checkpoints/mrsac-3robots.pt",
              "mjexplore/checkpoints/student-v6-3robots.json", "mjexplore/sim/motion_model.json"):
        assert f in names
    assert not any(n.split("/")[0] in ("training", "tests", "benchmarks") for n in names)
    assert "mjexplore/learning/configs/smoke.yaml" in names  # the training code lives inside the package


_NO_TORCH = """
import sys, importlib.abc
class _Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('torch', 'tensorboard'):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
sys.meta_path.insert(0, _Block())
from mjexplore.app.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _run_without_torch(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", _NO_TORCH, *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


def test_classic_exploration_needs_no_torch(tmp_path):
    out = _run_without_torch(["explore", "tiny/room5", "--robots", "1", "--time-limit", "20", "--out", "run"],
                             tmp_path)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "run" / "metrics.json").is_file()


def test_learned_planner_without_torch_says_what_to_install(tmp_path):
    out = _run_without_torch(["explore", "tiny/room5", "--robots", "1", "--planner", "student", "--out", "run"],
                             tmp_path)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "PyTorch" in lines[0] and "mjexplore[learn]" in lines[0]


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"mjexplore {mjexplore.__version__}"
