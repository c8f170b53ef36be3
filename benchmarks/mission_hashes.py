"""Hashes of the metrics of a fixed set of missions: every planner on every backend, through the CLI.

A refactoring that claims "behaviour unchanged" runs this before and after and compares: the same hashes mean the
same missions to the metric (wall-clock figures left out). The CLI is the contract both sides share, so the script
runs against any checkout (``--root``), whatever its module layout.

The stored file holds one machine's hashes. MuJoCo's physics is bit-identical on one machine, not across CPUs:
on another VM (AMD EPYC) 3 of the 23 missions, all on physics, hashed differently at the commit whose hashes were
stored, so compare two checkouts on one machine (``--root OLD`` against this one) rather than against the file.

    python benchmarks/mission_hashes.py [--root CHECKOUT] [--out FILE.json] [--check FILE.json]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

MISSIONS = [
    # (map, robots, planner, backend, extra flags)
    *[("room-32-32-4", 3, p, b, []) for p in ("nearest", "infogain", "minpos", "random", "student")
      for b in ("physics", "kinematic", "event")],
    *[("room-32-32-4", 3, "mrsac", b, ["--full-comm", "--comm-success", "0.8"]) for b in ("physics", "kinematic", "event")],
    ("maze-32-32-2", 4, "minpos", "physics", ["--comm-success", "0.6"]),
    ("maze-32-32-2", 4, "infogain:1,2,2", "event", ["--comm-success", "0.6"]),
    ("maze-32-32-2", 4, "oracle:1,2,2", "event", ["--comm-success", "0.6"]),
    *[("room-32-32-4", 3, "dmedrl", b, []) for b in ("physics", "event")],
]
WALL_CLOCK = ("wall_time_s", "real_time_factor", "time_split_s")


def _cli_module(root: Path) -> str:
    return "mjexplore.app.cli" if (root / "mjexplore" / "app" / "cli.py").exists() else "mjexplore.cli"


ADDED_CONFIG = ("event",)
"""Config sections added since the stored hashes (defaults that change nothing on these missions' backends)."""


def mission_hash(root: Path, spec: tuple, work: Path) -> tuple[str, dict]:
    """Run one mission of ``spec`` with the checkout at ``root``; the hash of its metrics and a few of them."""
    map_spec, robots, planner, backend, extra = spec
    out = work / f"{map_spec.replace('/', '_')}-{robots}-{planner}-{backend}"
    cmd = [sys.executable, "-m", _cli_module(root), "explore", map_spec, "--robots", str(robots), "--planner", planner,
           "--explore-backend", backend, "--seed", "0", "--out", str(out), *(extra or ["--comm-success", "0.8"])]
    done = subprocess.run(cmd, cwd=root, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed: {done.stderr.strip()[-500:]}")
    metrics = json.loads((out / "metrics.json").read_text())
    for key in WALL_CLOCK:
        metrics.pop(key, None)
    metrics.get("world", {}).pop("build_time_s", None)
    for key in ADDED_CONFIG:
        metrics.get("config", {}).pop(key, None)
    digest = hashlib.sha256(json.dumps(metrics, sort_keys=True).encode()).hexdigest()[:16]
    return digest, {k: metrics.get(k) for k in ("termination_reason", "coverage", "sim_time_s", "decisions")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1], help="checkout to run")
    ap.add_argument("--out", type=Path, default=None, help="write the hashes here (JSON)")
    ap.add_argument("--check", type=Path, default=None, help="compare with hashes written before; exit 1 if any differ")
    ns = ap.parse_args(argv)
    rows = {}
    with tempfile.TemporaryDirectory() as work:
        for spec in MISSIONS:
            key = "/".join(str(x) for x in spec[:4])
            digest, summary = mission_hash(ns.root.resolve(), spec, Path(work))
            rows[key] = {"hash": digest, **summary}
            print(json.dumps({"mission": key, **rows[key]}), flush=True)
    if ns.out is not None:
        ns.out.write_text(json.dumps(rows, indent=1, sort_keys=True) + "\n")
    if ns.check is not None:
        before = json.loads(ns.check.read_text())
        differ = sorted(k for k in rows.keys() | before.keys()
                        if rows.get(k, {}).get("hash") != before.get(k, {}).get("hash"))
        print(json.dumps({"missions": len(rows), "differ": differ}))
        return 1 if differ else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
