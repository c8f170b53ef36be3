"""Knowledge distillation (paper 3.4.2, section 4): train the robots' students on the teacher's labels.

Reads top to bottom: build (or finish) the dataset in ``out/dataset`` from the MR-SAC records; build one student per
robot (paper: "one teacher and n student networks"; robot i's student learns robot i's labels, and it knows which
robot it is from the layer its own position is drawn in); (resume: restore weights, optimiser, counters, RNG); then
per epoch: one pass over every robot's sequences with Adam on the cross-entropy of the masked policy against the
label a_p^i, an evaluation of the student team on the validation map, a log row and a checkpoint; stop when the
validation completion time has not improved for ``patience`` epochs (or after ``max_epochs``).

Batches. The students are recurrent and act over whole episodes from a zero state, so they train the same way:
truncated backpropagation through time over ``batch_size`` parallel *lanes* (the paper's batch of 64). Each lane
plays a robot's (episode, view) sequences back to back in step order, ``seq_len`` decisions per update, the RNN
state carried (detached) between updates and zeroed where a lane starts a new sequence. A sequence's last window
is padded by repeating its last sample, with zero weight. An update thus sees ``batch_size * seq_len`` decisions.

Evaluation: every robot runs its own student, on its own local observation, with its own recurrent state, through
`ParallelTeamExploreEnv` (limited communication at ``comm.success_prob``, kinematic backend, argmax actions,
``invalid_action="raise"``). The score is the mean completion time, an unfinished episode counting as the time
limit; lower is better.

Resume: a checkpoint (atomic, ``torch.load(weights_only=True)``) after every epoch holds the students, the
optimiser, the counters, the plateau state and the lane shuffler's RNG. Nothing else is random after the students'
seeded initialisation (done without touching torch's global generator), so a resumed run trains exactly as an
uninterrupted one. ``best.pt`` holds the students of the best validation epoch.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar, NamedTuple

import numpy as np
import torch

from mjexplore.envs import TEAM_EXPLORE, EnvConfig
from mjexplore.envs.parallel import ParallelTeamExploreEnv
from mjexplore.errors import MjexploreError
from mjexplore.mission.comm import CommConfig
from mjexplore.sim import BACKENDS
from mjexplore.sim.event import EventConfig
from mjexplore.sim.kinematic import KinematicConfig
from mjexplore.fileio import atomic_write_json, refuse_nonempty_run_folder
from mjexplore.policies.checkpoint import load_checkpoint, save_checkpoint
from mjexplore.policies.networks import Hidden
from mjexplore.policies.student import Student, StudentConfig
from mjexplore.policies.checkpoint import STUDENT_FORMAT
from mjexplore.learning.config import (SEED_RULE, ConfigKeyError, Rule, SacConfig, at_least, check_fields, load_config,
                                       nested_config, one_of, positive, widths)
from mjexplore.learning.csvlog import append_rows, trim_rows
from mjexplore.learning.distill_data import DatasetInfo, DistillDataset, build_dataset
from mjexplore.learning.rollout import VALIDATION_SEED_OFFSET, episode_seed
from mjexplore.learning.sac import resolve_device

CHECKPOINT = "checkpoint.pt"
BEST = "best.pt"
LOG = "distill_log.csv"
DATASET = "dataset"
LOG_FIELDS = ["epoch", "updates", "train_loss", "train_accuracy", "train_samples", "val_completion_time_s",
              "val_completed", "val_coverage", "best_epoch", "wall_time_s"]
_RESUMABLE_CHANGES = ("max_epochs", "patience", "device")
"""Config keys a resumed run may change (to train on); any other change is refused."""


@dataclass(frozen=True)
class DistillConfig:
    """A distillation run (paper 3.4 and section 4). The variant (Table 1) is given apart, as on the CLI."""

    MAP_KEYS: ClassVar[tuple[str, ...]] = ("validation_map",)

    views_per_record: int = 4
    """Local views generated per record, each with its own link outcomes."""
    comm: CommConfig = CommConfig()
    """The links of the dataset's replay (YAML: a mapping, e.g. ``comm: {success_prob: 0.6}``; never ``full``); the
    evaluation episodes use its ``success_prob`` (the paper trains at 80 %) with the team env's range, outage and
    period."""
    batch_size: int = 64
    """Parallel sequences (lanes) per update (paper: 64)."""
    seq_len: int = 4
    """Decisions per lane per update (truncated backpropagation through time)."""
    lr: float = 1e-3
    """Adam's learning rate (paper: 1e-3)."""
    max_epochs: int = 100
    patience: int = 5
    """Stop after this many epochs without a better validation completion time."""
    min_improvement_s: float = 0.0
    """A completion time must beat the best by more than this to count as better."""
    validation_map: str = ""
    """Map of the per-epoch evaluation; "" takes the teacher run's validation map."""
    eval_episodes: int = 3
    time_limit_s: float = 300.0
    max_decisions: int = 0
    """Decisions per evaluation episode at most; 0: no cap (an episode ends at the coverage goal or the time
    limit), so that best.pt is not chosen on episodes cut short."""
    backend: str = "kinematic"
    """The evaluation episodes' backend (`mjexplore.sim.BACKENDS`)."""
    device: str = "cpu"
    """Where the students train: "cpu", "cuda" or "auto" (cuda when available); they act on it too."""
    seed: int = 0
    """Seeds the students' initial weights, the lane shuffling, the dataset views and the evaluation starts."""
    student_conv_channels: tuple[int, ...] = ()
    """Extractor conv widths; empty: `StudentConfig`'s. Sizes Table 1 leaves open; small for smoke runs."""
    student_fc_dim: int = 0
    """0: `StudentConfig`'s."""
    student_rnn_hidden: int = 0
    """0: `StudentConfig`'s."""
    student_tconv_channels: tuple[int, ...] = ()
    """Empty: `StudentConfig`'s."""
    student_conv_width: int = 0
    """0: `StudentConfig`'s."""
    student_distance_features: bool = False
    """`StudentConfig.distance_features`."""

    RULES: ClassVar[dict[str, Rule]] = {
        **{name: at_least(1) for name in ("views_per_record", "batch_size", "seq_len", "max_epochs", "patience",
                                          "eval_episodes")},
        "max_decisions": at_least(0),
        "lr": positive(), "min_improvement_s": at_least(0), "time_limit_s": positive(),
        "backend": one_of(*BACKENDS), "device": one_of("cpu", "cuda", "auto"), "seed": SEED_RULE,
        "student_conv_channels": widths(allow_empty=True), "student_fc_dim": at_least(0),
        "student_rnn_hidden": at_least(0), "student_tconv_channels": widths(allow_empty=True),
        "student_conv_width": at_least(0),
    }

    RENAMED: ClassVar[dict[str, str]] = {"comm_success": "comm.success_prob", "comm_range_m": "comm.range_m",
                                         "comm_outage_s": "comm.outage_s", "comm_period_s": "comm.period_s"}
    """Keys of older configs (checkpoints store theirs) and the nested field each became."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "comm", nested_config("comm", CommConfig, self.comm, CommConfig()))
        if self.comm.full:
            raise ConfigKeyError("comm.full", "must be false: the students learn under limited links", True)
        check_fields(self, self.RULES)

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def stored_dict(cls, stored: dict) -> dict:
        """A config dict stored by any version (a checkpoint's ``distill_config``) in today's shape: the flat link
        keys of older versions moved into ``comm``."""
        stored = dict(stored)
        comm = dataclasses.asdict(CommConfig()) | stored.pop("comm", {})
        for old, new in cls.RENAMED.items():
            if old in stored:
                comm[new.split(".")[1]] = stored.pop(old)
        return cls().to_dict() | stored | {"comm": comm}

    def torch_device(self) -> torch.device:
        return resolve_device(self.device)

    def student_config(self, variant: int, n_robots: int, map_size: int) -> StudentConfig:
        """Table 1's ``variant`` for a team of ``n_robots`` (4 + n observation layers), with this run's sizes."""
        sizes = {"conv_channels": self.student_conv_channels, "fc_dim": self.student_fc_dim,
                 "rnn_hidden": self.student_rnn_hidden, "tconv_channels": self.student_tconv_channels,
                 "conv_width": self.student_conv_width}
        overrides = {k: v for k, v in sizes.items() if v}
        if self.student_distance_features:
            overrides["distance_features"] = True
        try:
            return StudentConfig.table1(variant, n_obs_channels=4 + n_robots, map_size=map_size, **overrides)
        except ValueError as exc:
            raise MjexploreError(f"student variant {variant}: {exc}") from None


def read_config(path: str | Path) -> DistillConfig:
    """A `DistillConfig` from YAML (every key checked)."""
    return load_config(path, DistillConfig)


@dataclass(frozen=True)
class DistillResult:
    out_dir: Path
    checkpoint: Path
    best_checkpoint: Path
    dataset: DatasetInfo
    variant: int
    epochs: int
    best_epoch: int
    best_completion_time_s: float
    stopped: str
    """"plateau", "max_epochs"."""
    wall_time_s: float


# -------------------------------------------------------------------------------------------------- batching
class Window(NamedTuple):
    """One update's samples for one robot: ``L`` active lanes x ``T`` steps."""

    lanes: np.ndarray
    """(L,) int64 lane of each row (its RNN state slot)."""
    index: np.ndarray
    """(L, T) int64 dataset sample indices (padding repeats a sequence's last sample)."""
    valid: np.ndarray
    """(L, T) bool, False at padding."""
    reset: np.ndarray
    """(L,) bool, True where the row starts a new sequence (its RNN state starts from zeros)."""


def plan_windows(sequences: list[np.ndarray], lanes: int, seq_len: int, rng: np.random.Generator) -> list[Window]:
    """An epoch of updates over ``sequences`` (each an index array in step order).

    Sequences are shuffled and dealt to the least-loaded of ``min(lanes, len(sequences))`` lanes; each lane plays
    its sequences back to back, cut into windows of ``seq_len``. Update k holds window k of every lane that has one.
    """
    if not sequences:
        return []
    n_lanes = min(lanes, len(sequences))
    lane_windows: list[list[tuple[np.ndarray, np.ndarray, bool]]] = [[] for _ in range(n_lanes)]
    for s in rng.permutation(len(sequences)):
        seq = sequences[s]
        lane = int(np.argmin([len(w) for w in lane_windows]))
        for k, start in enumerate(range(0, len(seq), seq_len)):
            part = seq[start : start + seq_len]
            valid = np.zeros(seq_len, dtype=bool)
            valid[: len(part)] = True
            lane_windows[lane].append((np.pad(part, (0, seq_len - len(part)), mode="edge"), valid, k == 0))
    out = []
    for k in range(max(len(w) for w in lane_windows)):
        rows = [(lane, *w[k]) for lane, w in enumerate(lane_windows) if k < len(w)]
        out.append(Window(np.array([r[0] for r in rows], np.int64), np.stack([r[1] for r in rows]),
                          np.stack([r[2] for r in rows]), np.array([r[3] for r in rows], bool)))
    return out


def select_hidden(hidden: Hidden, lanes: torch.Tensor, reset: torch.Tensor) -> Hidden:
    def pick(h: torch.Tensor) -> torch.Tensor:
        return h[:, lanes].masked_fill(reset[None, :, None], 0.0)

    return tuple(pick(h) for h in hidden) if isinstance(hidden, tuple) else pick(hidden)


def store_hidden(hidden: Hidden, lanes: torch.Tensor, new: Hidden) -> Hidden:
    def put(h: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
        h = h.clone()
        h[:, lanes] = n.detach()
        return h

    if isinstance(hidden, tuple):
        return tuple(put(h, n) for h, n in zip(hidden, new))
    return put(hidden, new)


def window_loss(student: Student, data: DistillDataset, window: Window, hidden: Hidden | None
                ) -> tuple[torch.Tensor, int, int, Hidden]:
    """Mean NLL of the labels over a window's valid samples; returns (loss, correct, count, state of all lanes).
    Where the data holds soft labels (``soft_targets``, DAgger's rollout scores), the cross-entropy with them.

    ``hidden`` holds every lane's RNN state ((layers, lanes, H), or a pair for an LSTM); None starts all at zero.
    """
    rows, t = window.index.shape
    flat = window.index.reshape(-1)
    dev = student.rnn.weight_hh_l0.device
    obs = torch.from_numpy(data.observations(flat)).to(dev).float().view(rows, t, *data.obs_shape)
    scale = torch.from_numpy(data.arrays["scale"][flat].astype(np.float32)).to(dev).view(rows, t, 1)
    mask = torch.from_numpy(data.masks(flat)).to(dev).view(rows, t, -1)
    label = torch.from_numpy(data.arrays["label"][flat]).to(dev).view(rows, t)
    valid = torch.from_numpy(window.valid).to(dev)
    lanes = torch.from_numpy(window.lanes).to(dev)
    if hidden is None:
        hidden = student.initial_hidden(int(window.lanes.max()) + 1)
    h0 = select_hidden(hidden, lanes, torch.from_numpy(window.reset).to(dev))
    log_probs, h1 = student(obs, scale, mask, h0)
    soft = data.soft_targets(flat) if hasattr(data, "soft_targets") else None
    if soft is not None and (soft[1][:, 1:] > 0).any():
        px = torch.from_numpy(soft[0].astype(np.int64)).to(dev).view(rows, t, -1)
        p = torch.from_numpy(soft[1]).to(dev).view(rows, t, -1)
        picked = torch.where(p > 0, log_probs.gather(-1, px), torch.zeros((), device=dev))
        nll = -(p * picked).sum(-1)
    else:  # hard labels only
        nll = -log_probs.gather(-1, label[..., None]).squeeze(-1)
    count = int(valid.sum())
    loss = (nll * valid).sum() / max(count, 1)
    correct = int(((log_probs.argmax(-1) == label) & valid).sum())
    return loss, correct, count, store_hidden(hidden, lanes, h1)


# ------------------------------------------------------------------------------------------------ evaluation
def evaluation_env_config(config: DistillConfig, map_spec: str, n_robots: int,
                          teacher_config: dict | None = None) -> EnvConfig:
    """The students' evaluation world; with ``teacher_config`` (the teacher checkpoint's stored SacConfig) its
    kinematic and event options, so that the students are scored in the world their teacher trained in."""
    world = {}
    if teacher_config is not None:
        stored = SacConfig.stored_dict(teacher_config)["env"]["explore"]
        world = {"kinematic": KinematicConfig(**stored["kinematic"]), "event": EventConfig(**stored["event"])}
    explore = dataclasses.replace(TEAM_EXPLORE, backend=config.backend, time_limit_s=config.time_limit_s,
                                  comm=dataclasses.replace(config.comm, full=False), **world)
    return EnvConfig(maps=(map_spec,), robots=n_robots, explore=explore,
                     max_decisions=config.max_decisions or 10**9, invalid_action="raise")


@torch.no_grad()
def run_students(students: list[Student], env_config: EnvConfig, map_spec: str, seed: int) -> dict:
    """One episode of the student team through `ParallelTeamExploreEnv`; returns the env's metrics.

    Robot i acts with ``students[i]`` on its own observation and mask, with its own recurrent state (argmax).
    """
    if len(students) != env_config.robots:
        raise MjexploreError(f"{len(students)} students for a team of {env_config.robots} robots")
    env = ParallelTeamExploreEnv(env_config)
    modes = [s.training for s in students]
    for s in students:
        s.eval()
    try:
        obs, infos = env.reset(seed=seed, options={"map": map_spec})
        agents = list(env.possible_agents)
        hidden: list[Hidden | None] = [None] * len(agents)
        dev = students[0].rnn.weight_hh_l0.device
        # An episode can be over at its reset (the start's scans already meet the coverage goal), with the
        # agents still listed: the exploration says when it has ended, not ``env.agents``.
        while env.agents and not env.exp.done:
            actions = {}
            for i, agent in enumerate(agents):
                o = torch.from_numpy(obs[agent]["map"]).to(dev).float()[None]
                sc = torch.from_numpy(obs[agent]["scale"]).to(dev).float()[None]
                m = torch.from_numpy(infos[agent]["action_mask"]).to(dev)[None]
                a, hidden[i] = students[i].act(o, sc, m, hidden[i], deterministic=True)
                actions[agent] = int(a[0])
            obs, _, _, _, infos = env.step(actions)
        return env.metrics()
    finally:
        env.close()
        for s, mode in zip(students, modes):
            s.train(mode)


def evaluate(students: list[Student], config: DistillConfig, map_spec: str, teacher_config: dict | None = None) -> dict:
    """Mean completion time (unfinished episodes count as the time limit), completed fraction, mean coverage."""
    env_cfg = evaluation_env_config(config, map_spec, len(students), teacher_config)
    runs = [run_students(students, env_cfg, map_spec, episode_seed(config.seed + VALIDATION_SEED_OFFSET, e))
            for e in range(config.eval_episodes)]
    times = [float(m["sim_time_s"]) if m["completed"] else config.time_limit_s for m in runs]
    return {"completion_time_s": float(np.mean(times)), "completed": float(np.mean([m["completed"] for m in runs])),
            "coverage": float(np.mean([m["coverage"] for m in runs]))}


# ----------------------------------------------------------------------------------------------- checkpoints
def load_student_checkpoint(path: str | Path) -> dict:
    """A student checkpoint's payload (``torch.load(weights_only=True)``), its format checked."""
    return load_checkpoint(path, STUDENT_FORMAT)


def _states(students: list[Student]) -> list[dict]:
    return [{k: v.detach().cpu().clone() for k, v in s.state_dict().items()} for s in students]


# ------------------------------------------------------------------------------------------------------ logs
def _prepare_log(path: Path, resume_epoch: int | None) -> None:
    if resume_epoch is None:
        path.unlink(missing_ok=True)
    else:
        trim_rows(path, lambda rows: [r for r in rows if int(r["epoch"]) <= resume_epoch])


def _append_log(path: Path, row: dict) -> None:
    append_rows(path, [row], LOG_FIELDS)


# -------------------------------------------------------------------------------------------------- training
def distill(teacher_ckpt: str | Path, records_dir: str | Path, variant: int, out_dir: str | Path,
            config: DistillConfig = DistillConfig(), resume: bool = False, progress: bool = False,
            max_epochs_here: int | None = None) -> DistillResult:
    """Run (or resume) a distillation run in ``out_dir`` for Table 1's ``variant``.

    Args:
        teacher_ckpt: the MR-SAC checkpoint (its actor is the teacher).
        records_dir: the MR-SAC run folder holding ``replay.npz`` (or the file).
        max_epochs_here: stop after this many epochs in this call (tests use it to simulate an interruption).

    Raises:
        MjexploreError: bad inputs; on resume, no checkpoint, or one of another variant, team or config.
    """
    t_start = time.perf_counter()
    out = Path(out_dir)
    if not resume:
        # A dataset build resumes; the files of a first epoch cut short before its checkpoint are rewritten.
        refuse_nonempty_run_folder(out, CHECKPOINT, reusable=(DATASET, "config.json", BEST, LOG))
    out.mkdir(parents=True, exist_ok=True)
    ckpt_path, best_path = out / CHECKPOINT, out / BEST
    state = None
    if resume:
        if not ckpt_path.exists():
            raise MjexploreError(f"{out}: nothing to resume (no {CHECKPOINT}); run without --resume to start")
        state = load_student_checkpoint(ckpt_path)
        if state["variant"] != variant:
            raise MjexploreError(f"{ckpt_path}: run is for student variant {state['variant']}, not {variant}; "
                                 f"resume with --variant {state['variant']} or use another --out")
        saved = DistillConfig.stored_dict(state["distill_config"])
        changed = sorted(k for k, v in config.to_dict().items() if saved.get(k) != v and k not in _RESUMABLE_CHANGES)
        if changed:
            raise MjexploreError(f"{ckpt_path}: config differs from the run's ({', '.join(changed)}); "
                                 "resume with the same config")
    teacher_payload = load_checkpoint(teacher_ckpt)
    info = build_dataset(teacher_ckpt, records_dir, out / DATASET, views_per_record=config.views_per_record,
                         comm=config.comm, seed=config.seed, progress=progress)
    data = DistillDataset.load(out / DATASET)
    n = data.n_robots
    if state is not None and state["n_robots"] != n:
        raise MjexploreError(f"{ckpt_path}: run is for {state['n_robots']} robots, the records for {n}")
    val_map = config.validation_map or teacher_payload.get("sac_config", {}).get("validation_map", "")
    if not val_map:
        raise MjexploreError("no validation map: set validation_map in the distillation config")
    student_cfg = config.student_config(variant, n, data.obs_shape[-1])
    device = config.torch_device()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(config.seed)
        students = [Student(student_cfg).to(device) for _ in range(n)]
    params = [p for s in students for p in s.parameters()]
    optimizer = torch.optim.Adam(params, lr=config.lr)
    rng = np.random.default_rng(config.seed)
    epoch = updates = 0
    best = {"score": math.inf, "epoch": 0}
    since_best = 0
    if state is not None:
        for s, sd in zip(students, state["students"]):
            s.load_state_dict(sd)
        optimizer.load_state_dict(state["optimizer"])
        rng.bit_generator.state = state["numpy_rng"]
        epoch, updates, since_best = state["epoch"], state["updates"], state["epochs_since_best"]
        best = dict(state["best"])
    atomic_write_json(out / "config.json", {"variant": variant, "teacher": str(teacher_ckpt),
                                            "records": str(records_dir), "distill_config": config.to_dict(),
                                            "student_config": student_cfg.to_dict()})
    log_path = out / LOG
    _prepare_log(log_path, epoch if state is not None else None)
    sequences = [data.sequences(i) for i in range(n)]
    if not any(sequences):
        raise MjexploreError(f"{out / DATASET}: the dataset has no samples (no robot ever had a local frontier)")

    def checkpoint() -> None:
        save_checkpoint(ckpt_path, {
            "format": STUDENT_FORMAT, "variant": variant, "n_robots": n, "student_config": student_cfg.to_dict(),
            "distill_config": config.to_dict(), "students": _states(students), "optimizer": optimizer.state_dict(),
            "epoch": epoch, "updates": updates, "best": best, "epochs_since_best": since_best,
            "numpy_rng": rng.bit_generator.state, "validation_map": val_map, "teacher": str(teacher_ckpt),
        })

    def stopped() -> str:
        if since_best >= config.patience and epoch > 0:
            return "plateau"
        return "max_epochs" if epoch >= config.max_epochs else ""

    epochs_here = 0
    while not stopped() and (max_epochs_here is None or epochs_here < max_epochs_here):
        # ---- train: one pass over every robot's sequences
        for s in students:
            s.train()
        plans = [plan_windows(seqs, config.batch_size, config.seq_len, rng) for seqs in sequences]
        hidden: list[Hidden | None] = [None] * n
        total_loss = total_correct = total_count = 0.0
        for k in range(max(len(p) for p in plans)):
            optimizer.zero_grad(set_to_none=True)
            for i in range(n):  # students are disjoint: backward one at a time, step once
                if k >= len(plans[i]):
                    continue
                if hidden[i] is None:
                    hidden[i] = students[i].initial_hidden(int(max(w.lanes.max() for w in plans[i])) + 1)
                li, correct, count, hidden[i] = window_loss(students[i], data, plans[i][k], hidden[i])
                li.backward()
                total_loss += li.detach().item() * count
                total_correct += correct
                total_count += count
            optimizer.step()
            updates += 1
        epoch += 1
        epochs_here += 1
        # ---- evaluate on the validation map
        ev = evaluate(students, config, val_map, teacher_payload.get("sac_config"))
        better = ev["completion_time_s"] < best["score"] - config.min_improvement_s
        if better or ev["completion_time_s"] == best["score"]:
            # A tie keeps the later, longer-trained students (common when every evaluation hits the time
            # limit), but only a real improvement resets the patience.
            best = {"score": ev["completion_time_s"], "epoch": epoch}
            since_best = 0 if better else since_best + 1
            save_checkpoint(best_path, {
                "format": STUDENT_FORMAT, "variant": variant, "n_robots": n, "student_config": student_cfg.to_dict(),
                "students": _states(students), "epoch": epoch, "best": best, "validation_map": val_map,
            })
        else:
            since_best += 1
        _append_log(log_path, {
            "epoch": epoch, "updates": updates, "train_loss": round(total_loss / max(total_count, 1), 6),
            "train_accuracy": round(total_correct / max(total_count, 1), 6), "train_samples": int(total_count),
            "val_completion_time_s": round(ev["completion_time_s"], 3), "val_completed": ev["completed"],
            "val_coverage": round(ev["coverage"], 6), "best_epoch": best["epoch"],
            "wall_time_s": round(time.perf_counter() - t_start, 2),
        })
        checkpoint()
    if not ckpt_path.exists():
        checkpoint()
    wall = round(time.perf_counter() - t_start, 2)
    result = DistillResult(out, ckpt_path, best_path, info, variant, epoch, best["epoch"], best["score"],
                           stopped() or "interrupted", wall)
    atomic_write_json(out / "summary.json", {k: str(v) if isinstance(v, Path) else v
                                             for k, v in dataclasses.asdict(result).items() if k != "dataset"})
    return result


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(prog="python -m mjexplore.learning.distill",
                                 description="Distil an MR-SAC teacher into per-robot students (paper 3.4)")
    ap.add_argument("--teacher", required=True, help="MR-SAC checkpoint (its actor is the teacher)")
    ap.add_argument("--records", required=True, help="MR-SAC run folder holding replay.npz (or the file)")
    ap.add_argument("--variant", type=int, default=6, help="student network of Table 1 (1..12; default 6)")
    ap.add_argument("--out", required=True, help="run folder (dataset/, checkpoint.pt, best.pt, distill_log.csv)")
    ap.add_argument("--config", help="YAML DistillConfig (default: the dataclass defaults)")
    ap.add_argument("--resume", action="store_true", help="continue the run in --out")
    ns = ap.parse_args(argv)
    config = read_config(ns.config) if ns.config else DistillConfig()
    result = distill(ns.teacher, ns.records, ns.variant, ns.out, config, resume=ns.resume, progress=True)
    print(json.dumps({k: str(v) if isinstance(v, Path) else v for k, v in dataclasses.asdict(result).items()
                      if k != "dataset"} | {"samples": result.dataset.samples}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
