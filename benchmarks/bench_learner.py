"""MR-SAC learner cost per config: parameters, median update wall time, batch shape, threads, layout.

Run: ``python benchmarks/bench_learner.py [--updates N] [--compile] [--two-threads]``. Prints one JSON line per
config and writes ``benchmarks/results/learner.json``. Configs: the shipped teacher (configs/teacher.yaml), the
library default networks (``SacConfig()``), the CPU-sized teacher (configs/teacher_cpu.yaml), and variants of the
last that change one option each (layout, the actor's passes, the critics' heads, norm, critic). Every learner
is built and warmed up first, then the timed updates go round-robin over the configs of one thread count, so a
busy machine slows them all alike: compare ratios within one run, not absolute figures across machines.

The batch is synthetic (random binary layers, 20 allowed pixels per robot and step, every step valid): an
update's cost depends on the shapes, not on the values. ``--compile`` adds torch.compile'd networks (a minute or
more of compilation before the first update) and ``--two-threads`` the learner on both cores (it then competes
with whatever else runs there); both are left out by default to keep the run under 3 minutes.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

from mjexplore.decision.observation import N_MAP_LAYERS, OBS_SIZE
from mjexplore.fileio import atomic_write_json
from mjexplore.learning.config import SacConfig, load_config
from mjexplore.learning.replay import Batch
from mjexplore.learning.sac import MrSac, build_networks

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "mjexplore" / "learning" / "configs"
ALLOWED_PER_ROBOT = 20


def synthetic_batch(config: SacConfig, seed: int = 0) -> Batch:
    """A replay-shaped batch of ``batch_size`` sequences of ``seq_len`` decisions (obs etc. seq_len + 1)."""
    rng = np.random.default_rng(seed)
    b, t, n, s = config.batch_size, config.seq_len, config.robots, OBS_SIZE
    obs = (rng.random((b, t + 1, N_MAP_LAYERS + n, s, s)) < 0.3).astype(np.float32)
    allowed = np.argsort(rng.random((b, t + 1, n, s * s)), axis=-1)[..., :ALLOWED_PER_ROBOT]
    mask = np.zeros((b, t + 1, n, s * s), bool)
    np.put_along_axis(mask, allowed, True, axis=-1)
    action = allowed[:, :t, :, 0].astype(np.int64)
    f = torch.from_numpy
    return Batch(f(obs), f(np.full((b, t + 1, 1), 0.1, np.float32)), f(mask), f(action),
                 f(rng.random((b, t)).astype(np.float32)), f(np.zeros((b, t), np.float32)),
                 f(np.ones((b, t), np.float32)))


@dataclasses.dataclass
class Case:
    name: str
    config: SacConfig
    threads: int
    compile: bool = False
    share_actor_pass: bool = True
    sac: MrSac | None = None
    batch: Batch | None = None
    times: list[float] = dataclasses.field(default_factory=list)
    warmup_s: float = 0.0

    def build(self) -> None:
        torch.manual_seed(self.config.seed)
        self.sac = MrSac(self.config, *build_networks(self.config))
        self.sac.share_actor_pass = self.share_actor_pass
        if self.compile:
            for net in (self.sac.actor, *self.sac.critics, *self.sac.targets):
                net.forward = torch.compile(net.forward, dynamic=False)
        self.batch = synthetic_batch(self.config)

    def update(self) -> float:
        torch.set_num_threads(self.threads)
        t0 = time.perf_counter()
        self.sac.update(self.batch)
        return time.perf_counter() - t0

    def row(self) -> dict:
        cfg, sac = self.config, self.sac
        median = float(np.median(self.times))
        return {
            "bench": "learner_update", "config": self.name, "device": str(sac.device),
            "actor_params": sum(p.numel() for p in sac.actor.parameters()),
            "critic_params": sum(p.numel() for p in sac.critics.parameters()),
            "sequences": cfg.batch_size, "seq_len": cfg.seq_len, "decisions": cfg.batch_size * cfg.seq_len,
            "map_size": OBS_SIZE, "robots": cfg.robots, "threads": self.threads,
            "channels_last": cfg.channels_last, "compile": self.compile, "norm": cfg.norm,
            "critic_head": cfg.critic_head, "critic_shared_head": cfg.critic_shared_head,
            "shared_actor_pass": sac.actor_pass_shared,
            "updates_timed": len(self.times), "update_wall_s": round(median, 4),
            "update_wall_s_min": round(min(self.times), 4), "updates_per_hour": int(3600 / median),
        }


def cases(with_compile: bool, with_two_threads: bool) -> list[Case]:
    teacher = load_config(CONFIGS / "teacher.yaml")
    cpu = load_config(CONFIGS / "teacher_cpu.yaml")
    out = [
        Case("teacher", teacher, 1),
        Case("default", SacConfig(), 1),
        Case("teacher_cpu", cpu, cpu.torch_threads or 1),
        Case("teacher_cpu, NCHW", dataclasses.replace(cpu, channels_last=False), cpu.torch_threads or 1),
        Case("teacher_cpu, two actor passes", cpu, cpu.torch_threads or 1, share_actor_pass=False),
        *([Case("teacher_cpu, " + ("a Q-map head per robot" if cpu.critic_shared_head else "one shared Q-map head"),
                dataclasses.replace(cpu, critic_shared_head=not cpu.critic_shared_head), cpu.torch_threads or 1)]
          if cpu.critic_head == "pixel" else []),
        *(Case(f"teacher_cpu, norm {n}", dataclasses.replace(cpu, norm=n), cpu.torch_threads or 1)
          for n in ("batch", "layer", "none") if n != cpu.norm),
        *(Case(f"teacher_cpu, {h} critic", dataclasses.replace(cpu, critic_head=h, critic_shared_head=False),
               cpu.torch_threads or 1) for h in ("scalar", "pixel") if h != cpu.critic_head),
    ]
    if with_two_threads:
        out += [Case("teacher, 2 threads", teacher, 2), Case("teacher_cpu, 2 threads", cpu, 2)]
    if with_compile:
        out.append(Case("teacher_cpu, compiled", cpu, cpu.torch_threads or 1, compile=True))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--updates", type=int, default=7, help="timed updates per config (after --warmup)")
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--compile", action="store_true", help="also time torch.compile'd networks")
    ap.add_argument("--two-threads", action="store_true",
                    help="also time 2 torch threads (both cores: meaningful only on an otherwise idle machine)")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "learner.json")
    args = ap.parse_args(argv)
    threads_before = torch.get_num_threads()
    todo = cases(args.compile, args.two_threads)
    for case in todo:
        case.build()
        for _ in range(args.warmup):
            case.warmup_s += case.update()
    # Round-robin, so that the machine's load falls on every config alike; one thread count at a time (switching
    # torch's thread pool between updates would time the switch).
    for threads in sorted({case.threads for case in todo}):
        group = [case for case in todo if case.threads == threads]
        for _ in range(args.updates):
            for case in group:
                case.times.append(case.update())
    torch.set_num_threads(threads_before)
    rows = []
    for case in todo:
        row = case.row()
        if case.compile:
            row["warmup_wall_s"] = round(case.warmup_s, 1)
        rows.append(row)
        print(json.dumps(row), flush=True)
    command = "python benchmarks/bench_learner.py" + " --compile" * args.compile + " --two-threads" * args.two_threads
    atomic_write_json(args.out, {"machine": platform.processor() or platform.machine(), "cpu_count": os.cpu_count(),
                                 "torch": torch.__version__, "command": command, "results": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
