"""Imitation by DAgger (Ross, Gordon & Bagnell 2011): students learn an expert's goals on their own states.

Why: distilling an MR-SAC teacher can only pass on what the teacher learned, and on two CPU cores the teacher
learns slowly. An expert (a classic planner, or a stronger one) labels every decision of every robot, on the
robot's own, communication-limited view, and the students learn those labels. Behaviour cloning alone trains on
the expert's states only, and a student's small errors lead it to states no label covers; DAgger rolls out a
mix of expert and students (the expert acts with probability beta, decaying each iteration) and labels the
states the students visit, so the dataset grows toward the students' own distribution.

The students take the frontier feature layers (`mjexplore.decision.features`: path costs, teammates' costs,
information gain, separation, claims), so the expert's utility is a per-pixel function of their input. They act
through `StudentPlanner`, in the exploration runner (the same re-decision rule as every planner), without goal
commitment, as the expert does. ``shared``: one network for every robot (the feature layers say which robot it
is), its weights stored once per robot so that checkpoints load as any student's; else one per robot (paper).

Per iteration k: collect ``episodes_per_iteration`` episodes on the training maps (beta = beta0 * decay^k),
append their labelled decisions to ``data/iter_k.npz`` (atomic), train ``epochs_per_iteration`` passes over the
whole dataset (truncated backpropagation through time over every robot's decision sequences, as
`mjexplore.learning.distill` trains), evaluate the students alone on the validation maps, log a row, save
``checkpoint.pt`` (and ``best.pt`` on the lowest validation completion time). ``--resume`` continues after the
last checkpoint; a chunk written before an interruption is reused, not collected again.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar

import numpy as np
import torch

from mjexplore.decision.features import FEATURE_LAYERS
from mjexplore.decision.observation import N_MAP_LAYERS, OBS_SIZE
from mjexplore.decision.selectors.base import Goal, GoalSelector, RobotView
from mjexplore.errors import MjexploreError
from mjexplore.fileio import atomic_write_bytes, atomic_write_json, refuse_nonempty_run_folder
from mjexplore.learning.config import (SEED_RULE, ConfigError, Rule, at_least, between, check_fields, load_config,
                                       names, nested_config, one_of, positive, widths)
from mjexplore.learning.csvlog import append_rows, trim_rows
from mjexplore.learning.distill import plan_windows, window_loss
from mjexplore.learning.rollout import episode_seed
from mjexplore.maps.catalog import resolve_map
from mjexplore.mission.runner import Exploration, ExploreConfig, explore
from mjexplore.policies.checkpoint import STUDENT_FORMAT, load_checkpoint, save_checkpoint
from mjexplore.policies.planners import StudentPlanner
from mjexplore.policies.registry import make_selector
from mjexplore.policies.student import Student, StudentConfig
from mjexplore.world.builder import build_world

CHECKPOINT = "checkpoint.pt"
BEST = "best.pt"
LOG = "dagger_log.csv"
DATA = "data"
LOG_FIELDS = ["iteration", "beta", "samples", "episodes", "collect_completion_s", "train_loss", "train_accuracy",
              "updates", "val_completion_s", "val_completed", "expert_val_completion_s", "best_iteration",
              "collect_s", "train_s", "validate_s", "wall_time_s"]
_RESUMABLE_CHANGES = ("iterations", "device")
N_FEATURES = len(FEATURE_LAYERS)


@dataclass(frozen=True)
class DaggerConfig:
    """A DAgger run: expert, worlds, schedule, students."""

    MAP_KEYS: ClassVar[tuple[str, ...]] = ("maps", "validation_maps")
    PLANNER_KEYS: ClassVar[tuple[str, ...]] = ("expert",)

    maps: tuple[str, ...] = ("room-32-32-4", "maze-32-32-2", "random-32-32-10")
    procedural_maps: int = 0
    """Adds this many procedural maps, alternating ``rooms:`` and ``maze:`` with seeds from 10000."""
    robots: int = 3
    expert: str = "infogain"
    """The labelling planner, as ``--planner`` names it (``infogain:G,D,C`` for other weights)."""
    explore: ExploreConfig = field(default_factory=lambda: ExploreConfig(backend="event"))
    """The missions of collection and validation (YAML: a mapping, e.g. ``explore: {backend: event, comm:
    {success_prob: 0.8}}``); the event world and the comm model's default 80 % links unless it says otherwise."""
    iterations: int = 8
    episodes_per_iteration: int = 12
    beta0: float = 1.0
    """Probability that the expert's goal is executed, in iteration 0."""
    beta_decay: float = 0.5
    epochs_per_iteration: int = 2
    batch_size: int = 16
    """Parallel sequences (lanes) per update."""
    seq_len: int = 16
    lr: float = 1e-3
    variant: int = 6
    """Table 1's student network."""
    shared: bool = True
    student_conv_channels: tuple[int, ...] = ()
    """Extractor conv widths; empty: `StudentConfig`'s (small for smoke runs)."""
    student_fc_dim: int = 0
    student_rnn_hidden: int = 0
    student_tconv_channels: tuple[int, ...] = ()
    student_conv_width: int = 0
    validation_maps: tuple[str, ...] = ("rooms:1999",)
    validation_episodes: int = 2
    """Episodes per validation map, each with its own seed."""
    seed: int = 0
    device: str = "cpu"

    RULES: ClassVar[dict[str, Rule]] = {
        **{k: at_least(1) for k in ("robots", "iterations", "episodes_per_iteration", "epochs_per_iteration",
                                    "batch_size", "seq_len", "validation_episodes")},
        "procedural_maps": at_least(0),
        "beta0": between(0, 1), "beta_decay": between(0, 1), "lr": positive(), "variant": between(1, 12),
        "device": one_of("cpu", "cuda", "auto"), "seed": SEED_RULE,
        "maps": names(allow_empty=True), "validation_maps": names(),
        "student_conv_channels": widths(allow_empty=True), "student_fc_dim": at_least(0),
        "student_rnn_hidden": at_least(0), "student_tconv_channels": widths(allow_empty=True),
        "student_conv_width": at_least(0),
    }

    def __post_init__(self) -> None:
        object.__setattr__(self, "explore", nested_config("explore", ExploreConfig, self.explore))
        check_fields(self, self.RULES)
        if not self.training_maps():
            raise ConfigError("maps", "must name at least one map (or set procedural_maps)", self.maps)

    def to_dict(self) -> dict:
        """Plain JSON values (tuples as lists, at every depth), as a checkpoint stores them."""
        return json.loads(json.dumps(dataclasses.asdict(self)))

    def training_maps(self) -> list[str]:
        procedural = [f"{'rooms' if k % 2 == 0 else 'maze'}:{10000 + k}" for k in range(self.procedural_maps)]
        return list(self.maps) + procedural

    def student_config(self) -> StudentConfig:
        sizes = {"conv_channels": self.student_conv_channels, "fc_dim": self.student_fc_dim,
                 "rnn_hidden": self.student_rnn_hidden, "tconv_channels": self.student_tconv_channels,
                 "conv_width": self.student_conv_width}
        try:
            return StudentConfig.table1(self.variant, n_obs_channels=N_MAP_LAYERS + self.robots,
                                        n_feature_layers=N_FEATURES, **{k: v for k, v in sizes.items() if v})
        except ValueError as exc:
            raise MjexploreError(f"student variant {self.variant}: {exc}") from None

    def torch_device(self) -> torch.device:
        if self.device == "auto":
            return torch.device("cuda" if torch.cuda.is_available() else "cpu")
        return torch.device(self.device)


def read_config(path: str | Path) -> DaggerConfig:
    return load_config(path, DaggerConfig)


# ---------------------------------------------------------------------------------------------- the dataset
class ImitationData:
    """Labelled decisions in memory: bit-packed layers and masks, sparse feature values (frontier pixels only).

    Arrays (N samples): ``obs`` (N, P) uint8, ``mask`` (N, Q) uint8, ``scale`` (N,) float32, ``label``, ``robot``,
    ``episode``, ``step`` (N,) int64; ``feat_start`` (N + 1,) offsets into ``feat_px`` (M,) int32 flat pixels and
    ``feat_val`` (M, 5) float16.
    """

    FIELDS = ("obs", "mask", "scale", "label", "robot", "episode", "step", "feat_start", "feat_px", "feat_val")

    def __init__(self, arrays: dict[str, np.ndarray], n_robots: int, size: int = OBS_SIZE):
        self.arrays = arrays
        self.n_robots = n_robots
        self.size = size
        self.obs_shape = (N_MAP_LAYERS + n_robots + N_FEATURES, size, size)

    @classmethod
    def concat(cls, chunks: list[dict[str, np.ndarray]], n_robots: int) -> ImitationData:
        if not chunks:
            raise MjexploreError("no labelled decisions collected yet")
        arrays = {k: np.concatenate([c[k] for c in chunks]) for k in cls.FIELDS if k != "feat_start"}
        starts, base = [], 0
        for c in chunks:
            starts.append(c["feat_start"][:-1] + base)
            base += int(c["feat_start"][-1])
        arrays["feat_start"] = np.concatenate(starts + [np.array([base], np.int64)])
        return cls(arrays, n_robots)

    def __len__(self) -> int:
        return int(self.arrays["label"].shape[0])

    def sequences(self, robots: list[int]) -> list[np.ndarray]:
        """Sample indices of each (episode, robot) decision sequence of ``robots``, each in step order."""
        out = []
        for r in robots:
            idx = np.flatnonzero(self.arrays["robot"] == r)
            if idx.size:
                cuts = np.flatnonzero(np.diff(self.arrays["episode"][idx])) + 1
                out += np.split(idx, cuts)
        return out

    def observations(self, idx: np.ndarray) -> np.ndarray:
        """(K, C, S, S) float32 inputs of samples ``idx``: the layers, then the feature layers."""
        idx = np.asarray(idx)
        c_obs = N_MAP_LAYERS + self.n_robots
        s = self.size
        out = np.zeros((len(idx), *self.obs_shape), dtype=np.float32)
        out[:, :c_obs] = np.unpackbits(self.arrays["obs"][idx], axis=1, count=c_obs * s * s).reshape(len(idx), c_obs, s, s)
        feats = out[:, c_obs:].reshape(len(idx), N_FEATURES, s * s)
        for row, k in enumerate(idx):
            a, b = self.arrays["feat_start"][k], self.arrays["feat_start"][k + 1]
            feats[row][:, self.arrays["feat_px"][a:b]] = self.arrays["feat_val"][a:b].T
        return out

    def masks(self, idx: np.ndarray) -> np.ndarray:
        return np.unpackbits(self.arrays["mask"][np.asarray(idx)], axis=1, count=self.size**2).astype(bool)


def chunk_from_samples(samples: list[dict]) -> dict[str, np.ndarray]:
    """The arrays of one chunk of `DaggerSelector` samples."""
    px = [s["feat_px"] for s in samples]
    starts = np.concatenate([[0], np.cumsum([len(p) for p in px])]).astype(np.int64)
    return {
        "obs": np.stack([s["obs"] for s in samples]), "mask": np.stack([s["mask"] for s in samples]),
        "scale": np.array([s["scale"] for s in samples], np.float32),
        **{k: np.array([s[k] for s in samples], np.int64) for k in ("label", "robot", "episode", "step")},
        "feat_start": starts, "feat_px": np.concatenate(px).astype(np.int32),
        "feat_val": np.concatenate([s["feat_val"] for s in samples]).astype(np.float16),
    }


def save_chunk(path: Path, arrays: dict[str, np.ndarray]) -> None:
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def load_chunk(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in ImitationData.FIELDS}


# ------------------------------------------------------------------------------------------------ collection
class DaggerSelector(GoalSelector):
    """Executes the expert's goal with probability ``beta``, else the students'; records the expert's label of
    every decision on the deciding robot's own candidates."""

    name = "dagger"
    uses_info_gain = True

    def __init__(self, expert: GoalSelector, students: StudentPlanner, beta: float, rng: np.random.Generator,
                 episode: int):
        self.expert, self.students, self.beta, self.mix, self.episode = expert, students, beta, rng, episode
        self.claim_radius_m = expert.claim_radius_m
        self.samples: list[dict] = []
        self._steps: list[int] = []

    def reset(self, n_robots: int, rng: np.random.Generator) -> None:
        super().reset(n_robots, rng)
        self.expert.reset(n_robots, rng)
        self.students.reset(n_robots, rng)
        self._steps = [0] * n_robots

    def choose(self, view: RobotView) -> Goal | None:
        cand = self.students.candidates(view)
        mine = self.students.goal_from(view, cand)  # the students' recurrent state steps at every decision
        theirs = self.expert.choose(view)
        label = expert_pixel(cand, theirs)
        if label is not None:
            nz = np.flatnonzero(cand.features.reshape(N_FEATURES, -1).any(axis=0) | cand.obs.layers[3].reshape(-1).astype(bool))
            self.samples.append({
                "obs": np.packbits(cand.obs.layers), "mask": np.packbits(cand.mask),
                "scale": cand.obs.scale_m_per_px, "label": label, "robot": view.index, "episode": self.episode,
                "step": self._steps[view.index], "feat_px": nz,
                "feat_val": cand.features.reshape(N_FEATURES, -1)[:, nz].T,
            })
            self._steps[view.index] += 1
        return theirs if self.mix.random() < self.beta else mine


def expert_pixel(cand, goal: Goal | None) -> int | None:
    """The flat pixel of the expert's goal on the robot's candidates (its own pixel for "stay" where the mask
    allows it); None when the label has no pixel the student may choose."""
    size = cand.obs.size
    if goal is None or goal.frontier is None:
        return cand.own_pixel if cand.mask[cand.own_pixel] else None
    r, c = cand.obs.frontier_px[goal.frontier]
    px = int(r * size + c)
    return px if cand.mask[px] else None


def run_episode(selector: GoalSelector, map_spec: str, config: DaggerConfig, seed: int) -> dict:
    world = build_world(resolve_map(map_spec), config.robots, seed=seed)
    return explore(Exploration(world, selector, config.explore, seed=seed))


def completion_s(metrics: dict) -> float:
    """Simulated seconds to the coverage goal; an unfinished mission counts as its time limit."""
    return float(metrics["sim_time_s"] if metrics["completed"] else metrics["time_limit_s"])


def validation_runs(config: DaggerConfig) -> list[tuple[str, int]]:
    return [(m, episode_seed(config.seed + 7919, e)) for m in config.validation_maps
            for e in range(config.validation_episodes)]


def validate(make: callable, config: DaggerConfig) -> dict:
    """Mean completion time and completed fraction of a planner over the validation runs."""
    runs = [run_episode(make(), m, config, s) for m, s in validation_runs(config)]
    return {"completion_s": float(np.mean([completion_s(r) for r in runs])),
            "completed": float(np.mean([r["completed"] for r in runs]))}


# -------------------------------------------------------------------------------------------------- training
def _states(students: list[Student], n: int) -> list[dict]:
    states = [{k: v.detach().cpu().clone() for k, v in s.state_dict().items()} for s in students]
    return states * n if len(states) == 1 else states


def train_epoch(students: list[Student], data: ImitationData, config: DaggerConfig, optimizer,
                rng: np.random.Generator) -> tuple[float, float, int]:
    """One pass over every decision sequence; returns (mean loss, accuracy, updates)."""
    groups = [list(range(config.robots))] if len(students) == 1 else [[i] for i in range(config.robots)]
    plans = [plan_windows(data.sequences(g), config.batch_size, config.seq_len, rng) for g in groups]
    hidden: list = [None] * len(students)
    loss_sum = correct = count = updates = 0
    for s in students:
        s.train()
    for k in range(max((len(p) for p in plans), default=0)):
        optimizer.zero_grad(set_to_none=True)
        for i, plan in enumerate(plans):
            if k >= len(plan):
                continue
            if hidden[i] is None:
                hidden[i] = students[i].initial_hidden(int(max(w.lanes.max() for w in plan)) + 1)
            loss, c, n, hidden[i] = window_loss(students[i], data, plan[k], hidden[i])
            loss.backward()
            loss_sum += loss.detach().item() * n
            correct += c
            count += n
        optimizer.step()
        updates += 1
    for s in students:
        s.eval()
    return loss_sum / max(count, 1), correct / max(count, 1), updates


@dataclass(frozen=True)
class DaggerResult:
    out_dir: Path
    checkpoint: Path
    best_checkpoint: Path
    iterations: int
    samples: int
    best_iteration: int
    best_completion_s: float
    expert_completion_s: float
    wall_time_s: float


def dagger(config: DaggerConfig, out_dir: str | Path, resume: bool = False,
           max_iterations_here: int | None = None) -> DaggerResult:
    """Run (or resume) a DAgger run in ``out_dir``; ``max_iterations_here`` stops early (tests: an interruption)."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    if not resume:
        refuse_nonempty_run_folder(out, CHECKPOINT, reusable=(DATA,))
    (out / DATA).mkdir(parents=True, exist_ok=True)
    ckpt_path, best_path, log_path = out / CHECKPOINT, out / BEST, out / LOG
    state = None
    if resume:
        if not ckpt_path.exists():
            raise MjexploreError(f"{out}: nothing to resume (no {CHECKPOINT}); run without --resume to start")
        state = load_checkpoint(ckpt_path, STUDENT_FORMAT)
        saved = state.get("dagger_config", {})
        changed = sorted(k for k, v in config.to_dict().items() if saved.get(k) != v and k not in _RESUMABLE_CHANGES)
        if changed:
            raise MjexploreError(f"{ckpt_path}: config differs from the run's ({', '.join(changed)}); "
                                 "resume with the same config")
    n = config.robots
    student_cfg = config.student_config()
    device = config.torch_device()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        students = [Student(student_cfg).to(device) for _ in range(1 if config.shared else n)]
    for s in students:
        s.eval()
    optimizer = torch.optim.Adam([p for s in students for p in s.parameters()], lr=config.lr)
    rng = np.random.default_rng(config.seed)
    iteration, best = 0, {"score": math.inf, "iteration": 0}
    if state is not None:
        for s, sd in zip(students, state["students"]):
            s.load_state_dict(sd)
        optimizer.load_state_dict(state["optimizer"])
        rng.bit_generator.state = state["numpy_rng"]
        iteration, best = int(state["iteration"]), dict(state["best"])
        trim_rows(log_path, lambda rows: [r for r in rows if int(r["iteration"]) <= iteration])
    else:
        log_path.unlink(missing_ok=True)
    atomic_write_json(out / "config.json", {"dagger_config": config.to_dict(), "student_config": student_cfg.to_dict()})
    expert_val = _expert_validation(config, out)
    maps = config.training_maps()
    team = [students[0]] * n if config.shared else students

    def payload(kind: str) -> dict:
        body = {"format": STUDENT_FORMAT, "variant": config.variant, "n_robots": n, "trainer": "dagger",
                "student_config": student_cfg.to_dict(), "students": _states(students, n), "commit": False,
                "expert": config.expert, "iteration": iteration, "best": best, "validation_maps": list(config.validation_maps)}
        if kind == "checkpoint":
            body |= {"dagger_config": config.to_dict(), "optimizer": optimizer.state_dict(),
                     "numpy_rng": rng.bit_generator.state}
        return body

    here = 0
    while iteration < config.iterations and (max_iterations_here is None or here < max_iterations_here):
        beta = config.beta0 * config.beta_decay ** iteration
        chunk_path = out / DATA / f"iter_{iteration:03d}.npz"
        meta_path = chunk_path.with_suffix(".json")
        t_collect = time.perf_counter()
        if not (chunk_path.exists() and meta_path.exists()):
            samples, times = [], []
            for e in range(config.episodes_per_iteration):
                gid = iteration * config.episodes_per_iteration + e
                seed = episode_seed(config.seed, gid)
                sel = DaggerSelector(make_selector(config.expert), StudentPlanner(students=team, commit=False),
                                     beta, np.random.default_rng(seed), gid)
                times.append(completion_s(run_episode(sel, maps[gid % len(maps)], config, seed)))
                samples += sel.samples
            if not samples:
                raise MjexploreError("an iteration collected no labelled decisions (no frontiers on the maps?)")
            save_chunk(chunk_path, chunk_from_samples(samples))
            atomic_write_json(meta_path, {"episodes": config.episodes_per_iteration, "beta": beta,
                                          "completion_s": times})
        meta = json.loads(meta_path.read_text())
        chunks = [load_chunk(p) for p in sorted((out / DATA).glob("iter_*.npz"))
                  if int(p.stem.split("_")[1]) <= iteration]
        data = ImitationData.concat(chunks, n)
        t_train = time.perf_counter()
        losses = [train_epoch(students, data, config, optimizer, rng) for _ in range(config.epochs_per_iteration)]
        t_validate = time.perf_counter()
        ev = validate(lambda: StudentPlanner(students=team, commit=False), config)
        t_end = time.perf_counter()
        iteration += 1
        here += 1
        if ev["completion_s"] <= best["score"]:
            best = {"score": ev["completion_s"], "iteration": iteration}
            save_checkpoint(best_path, payload("best"))
        append_rows(log_path, [{
            "iteration": iteration, "beta": round(beta, 4), "samples": len(data), "episodes": meta["episodes"],
            "collect_completion_s": round(float(np.mean(meta["completion_s"])), 1),
            "train_loss": round(losses[-1][0], 5), "train_accuracy": round(losses[-1][1], 4),
            "updates": sum(x[2] for x in losses), "val_completion_s": round(ev["completion_s"], 1),
            "val_completed": ev["completed"], "expert_val_completion_s": round(expert_val["completion_s"], 1),
            "best_iteration": best["iteration"], "collect_s": round(t_train - t_collect, 1),
            "train_s": round(t_validate - t_train, 1), "validate_s": round(t_end - t_validate, 1),
            "wall_time_s": round(t_end - t0, 1)}], LOG_FIELDS)
        save_checkpoint(ckpt_path, payload("checkpoint"))
    if not ckpt_path.exists():
        save_checkpoint(ckpt_path, payload("checkpoint"))
    samples = sum(int(np.load(p)["label"].shape[0]) for p in (out / DATA).glob("iter_*.npz"))
    result = DaggerResult(out, ckpt_path, best_path, iteration, samples, best["iteration"], best["score"],
                          expert_val["completion_s"], round(time.perf_counter() - t0, 2))
    atomic_write_json(out / "summary.json", {k: str(v) if isinstance(v, Path) else v
                                             for k, v in dataclasses.asdict(result).items()})
    return result


def _expert_validation(config: DaggerConfig, out: Path) -> dict:
    """The expert's own score on the validation runs (computed once per run folder)."""
    path = out / "expert_validation.json"
    if path.exists():
        return json.loads(path.read_text())
    ev = validate(lambda: make_selector(config.expert), config)
    atomic_write_json(path, ev)
    return ev
