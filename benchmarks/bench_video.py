"""What a video costs: the main job (`make explore`'s command) with and without ``--video``, side by side.

Runs the CLI as a user does (process start, world build, simulation, and with ``--video`` the video process
that draws frames while the simulation runs), alternating the two variants ``--repeats`` times, and reports
the wall-time ratio with its spread. Write the figures with ``--out``.

    python benchmarks/bench_video.py --repeats 3 --out benchmarks/results/video.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

MAIN_JOB = ["explore", "room-32-32-4", "--robots", "3", "--planner", "minpos", "--comm-success", "0.8", "--seed", "0"]


def run_once(video: bool, extra: list[str], folder: Path, code: Path | None = None) -> float:
    """Wall seconds of one run; ``code``: run the mjexplore checkout there instead (e.g. a worktree of the
    previous commit), to compare against it in the same session."""
    out = folder / ("video" if video else "plain")
    cmd = [sys.executable, "-c", "import sys; from mjexplore.app.cli import main; sys.exit(main())", *MAIN_JOB,
           "--out", str(out), *extra]
    env = os.environ | {"TQDM_DISABLE": "1"}
    if code is not None:
        env["PYTHONPATH"] = str(code)
    if video:
        cmd += ["--video", str(out / "exploration.mp4")]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, env=env, cwd=code)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--view", default="track")
    p.add_argument("--no-shadows", action="store_true", help="time --video --no-shadows")
    p.add_argument("--out", type=Path, default=None, help="write the figures here as JSON")
    p.add_argument("--previous", type=Path, default=None, metavar="CHECKOUT",
                   help="also time --video with the code of this checkout (e.g. `git worktree add /tmp/prev HEAD~1`)")
    a = p.parse_args(argv)
    plain, video, previous = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        run_once(False, [], Path(tmp))  # warm the caches (numba, the OS's file cache) before timing
        for _ in range(a.repeats):
            plain.append(run_once(False, [], Path(tmp)))
            video.append(run_once(True, ["--view", a.view] + (["--no-shadows"] if a.no_shadows else []), Path(tmp)))
            if a.previous is not None:
                previous.append(run_once(True, [], Path(tmp), a.previous.resolve()))
    ratios = [v / q for v, q in zip(video, plain)]
    result = {
        "command": "mjexplore " + " ".join(MAIN_JOB), "view": a.view, "shadows": not a.no_shadows,
        "cpus": os.cpu_count(),
        "repeats": a.repeats, "plain_wall_s": [round(x, 2) for x in plain], "video_wall_s": [round(x, 2) for x in video],
        "video_vs_plain_ratio": round(statistics.median(ratios), 2),
        "ratio_range": [round(min(ratios), 2), round(max(ratios), 2)],
    }
    if previous:
        result["previous_video_wall_s"] = [round(x, 2) for x in previous]
        result["previous_vs_plain_ratio"] = round(statistics.median(p / q for p, q in zip(previous, plain)), 2)
    print(json.dumps(result))
    if a.out is not None:
        from mjexplore.fileio import atomic_write_json

        atomic_write_json(a.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
