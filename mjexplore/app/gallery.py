"""The README's gallery: the main job recorded with each 3D view, a still from each, and the summary picture.

    python -m mjexplore.app.gallery docs/gallery        (what `make gallery` runs)

Writes ``{view}.jpg`` (the frame at 40 % of the mission), ``summary.png`` and ``exploration.mp4`` (the track
view with smaller and half as many frames, about 1 MB, so that the repository can hold it).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import cv2

from mjexplore.errors import MjexploreError
from mjexplore.fileio import atomic_write_bytes
from mjexplore.maps.catalog import resolve_map
from mjexplore.mission.comm import CommConfig
from mjexplore.mission.runner import Exploration, ExploreConfig, explore
from mjexplore.policies.registry import make_selector
from mjexplore.viz.recorder import ExplorationRecorder
from mjexplore.viz.scene import VIEWS
from mjexplore.world.builder import build_world

MAP, ROBOTS, PLANNER, SEED = "room-32-32-4", 3, "minpos", 0
"""The main job (`make explore`)."""
STILL_AT = 0.4


def record(view: str, video: Path, png: Path | None, size_px: int, frame_period_s: float = 0.5) -> None:
    world = build_world(resolve_map(MAP), ROBOTS, seed=SEED)
    exp = Exploration(world, make_selector(PLANNER), ExploreConfig(comm=CommConfig(success_prob=0.8)), seed=SEED)
    rec = ExplorationRecorder(exp, video, size_px=size_px, view=view, frame_period_s=frame_period_s)
    exp.tick_hooks.append(rec)
    try:
        explore(exp)
        rec.close(png_path=png)
    except BaseException:
        rec.discard()
        raise


def still(video: Path, at: float = STILL_AT):
    cap = cv2.VideoCapture(str(video))
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
    cap.set(cv2.CAP_PROP_POS_FRAMES, int(at * max(0, n - 1)))
    ok, frame = cap.read()
    if not ok:
        raise MjexploreError(f"could not read frame {int(at * max(0, n - 1))} of {video}")
    return frame  # BGR, as cv2.imencode wants


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("out", type=Path)
    p.add_argument("--video-size", type=int, default=320, help="side of each half of the committed video")
    p.add_argument("--video-period", type=float, default=1.0, help="simulated seconds per frame of that video")
    a = p.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for view in VIEWS:
            video = Path(tmp) / f"{view}.mp4"
            record(view, video, a.out / "summary.png" if view == "track" else None, 512)
            ok, jpg = cv2.imencode(".jpg", still(video), [cv2.IMWRITE_JPEG_QUALITY, 88])
            if not ok:
                raise MjexploreError(f"could not encode the still of {video} as JPEG")
            atomic_write_bytes(a.out / f"{view}.jpg", jpg.tobytes())
            print(f"wrote {a.out / f'{view}.jpg'}")
        record("track", Path(tmp) / "small.mp4", None, a.video_size, a.video_period)
        atomic_write_bytes(a.out / "exploration.mp4", (Path(tmp) / "small.mp4").read_bytes())
    print(f"wrote {a.out / 'summary.png'} and {a.out / 'exploration.mp4'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
