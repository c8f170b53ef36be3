"""How often a DAgger-trained checkpoint picks its expert's goal on missions it never trained on.

Run: ``python benchmarks/imitation_agreement.py CONFIG.yaml CHECKPOINT [--robots N] [--episodes E]
[--maps training|validation] [--out FILE.json]``. The checkpoint drives (beta 0) missions of the DAgger config at
episodes its run never collected, the expert labels every decision, and the accuracy and NLL are computed as
training computes them (teacher forcing, the same masks). Read beside the run's ``train_accuracy``: a gap between
the two says the network lacks data more than updates. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import torch

from mjexplore.errors import MjexploreError, error_line
from mjexplore.fileio import atomic_write_json
from mjexplore.learning.dagger import collect, make_networks, read_config
from mjexplore.learning.distill import plan_windows, window_loss
from mjexplore.learning.imitation_data import ImitationData, chunk_arrays

FRESH_SEED_OFFSET = 1_000_003
"""The missions are iteration 0's of the config with its seed moved by this much: seeds no DAgger run of the
config collected, nor validated on (`VALIDATION_SEED_OFFSET`)."""


def agreement(config, checkpoint: Path, episodes: int) -> dict:
    start = {"init_teacher": str(checkpoint)} if config.network == "teacher" else {"init_students": str(checkpoint)}
    nets = make_networks(dataclasses.replace(config, **start))
    nets.start()
    fresh = dataclasses.replace(config, seed=config.seed + FRESH_SEED_OFFSET, beta0=0.0, label_fraction=1.0,
                                episodes_per_iteration=episodes)
    decisions, times = collect(fresh, 0, nets)
    data = ImitationData.concat([chunk_arrays(decisions)], config.robots)
    weight = data.arrays["weight"] > 0
    rng = np.random.default_rng(config.seed)
    correct = count = 0
    nll = 0.0
    with torch.no_grad():
        if config.network == "teacher":
            from mjexplore.learning.teacher_dagger import team_window_loss

            runs = [(nets.actor, team_window_loss, data.sequences([0]))]
        else:
            groups = [list(range(config.robots))] if config.shared else [[i] for i in range(config.robots)]
            runs = [(nets.students[k], window_loss, data.sequences(g)) for k, g in enumerate(groups)]
        for net, loss_of, sequences in runs:
            hidden = None
            for window in plan_windows(sequences, config.batch_size, config.seq_len, rng):
                if loss_of is window_loss:
                    window = window._replace(valid=window.valid & weight[window.index])
                loss, c, k, hidden = loss_of(net, data, window, hidden)
                correct, count, nll = correct + c, count + k, nll + float(loss) * k
    return {"checkpoint": str(checkpoint), "expert": config.expert, "robots": config.robots,
            "missions": len(times), "mean_completion_s": round(float(np.mean(times)), 1),
            "labelled_decisions": count, "accuracy": round(correct / max(count, 1), 4),
            "nll": round(nll / max(count, 1), 4)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("config", type=Path)
    p.add_argument("checkpoint", type=Path)
    p.add_argument("--robots", type=int, default=None)
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--maps", choices=("training", "validation"), default="training",
                   help="the config's training maps (at fresh seeds) or its validation maps")
    p.add_argument("--out", type=Path, default=None)
    ns = p.parse_args(argv)
    torch.set_num_threads(1)
    try:
        config = read_config(ns.config)
        if ns.robots is not None:
            config = dataclasses.replace(config, robots=ns.robots)
        if ns.maps == "validation":
            config = dataclasses.replace(config, maps=tuple(config.validation_maps), procedural_maps=0)
        result = {"config": str(ns.config), "maps": ns.maps} | agreement(config, ns.checkpoint, ns.episodes)
    except MjexploreError as exc:
        print(f"imitation_agreement: error: {error_line(exc)}", file=sys.stderr)
        return 2
    print(json.dumps(result))
    if ns.out:
        atomic_write_json(ns.out, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
