"""Typed training configs, read from YAML with every key checked (a typo is an error, not a silent default)."""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass
from pathlib import Path

import yaml

from mjexplore.errors import MjexploreError


@dataclass(frozen=True)
class SacConfig:
    """MR-SAC training run (paper section 4, Algorithm 1)."""

    maps: tuple[str, ...] = ("tiny/four_rooms",)
    """Training maps (bundled names or files); episodes cycle through them."""
    procedural_maps: int = 0
    """Also cycle through this many procedural layouts (rooms:1000, rooms:1001, ...)."""
    validation_map: str = "tiny/two_rooms"
    """Map of the periodic evaluation (completion time)."""
    robots: int = 3
    backend: str = "kinematic"
    """"kinematic" for speed or "physics" (the reference)."""
    kinematic_scan_mode: str = "rate"
    """Kinematic backend only: "rate" (every LiDAR period, as physics) or "distance" (after moving
    ``kinematic_scan_distance_m``, and before every decision; the speed and completion-time gap of each are
    in benchmarks/results/backends.json)."""
    kinematic_scan_distance_m: float = 0.25
    """0.25 m, as the shipped checkpoints were trained (`KinematicConfig`'s own default is 1 m)."""
    comm_success: float = 0.8
    time_limit_s: float = 300.0
    max_decisions: int = 80
    total_env_steps: int = 300
    """Decisions to collect in all."""
    buffer_episodes: int = 500
    batch_size: int = 8
    """Sequences per update."""
    seq_len: int = 4
    """Decisions per sequence (the LSTMs start from zeros at a sequence's start)."""
    learning_starts: int = 20
    """Env steps collected before the first update."""
    updates_per_step: float = 0.5
    gamma: float = 0.99
    tau: float = 0.005
    lr_actor: float = 3e-4
    lr_critic: float = 3e-4
    lr_alpha: float = 3e-4
    init_alpha: float = 0.1
    target_entropy_ratio: float = 0.3
    """H_d per robot = ratio * log(number of allowed actions), per sample."""
    reward_scale: float = 0.01
    """Rewards (square metres, metres, seconds) times this before the Bellman backup."""
    grad_clip: float = 10.0
    checkpoint_every: int = 20
    """Updates between checkpoints (an interruption loses at most this many)."""
    eval_every: int = 50
    """Updates between evaluations on the validation map (0: never)."""
    eval_episodes: int = 1
    rollout_workers: int = 0
    """Parallel rollout processes (0: collect in the learner's process)."""
    episodes_per_round: int = 1
    """Episodes collected between learning phases (by the workers, in parallel)."""
    rollout_backend: str = "local"
    """"local" worker processes, or "ray": ``rollout_workers`` Ray actors (on a local Ray, or a cluster)."""
    ray_address: str = ""
    """Ray cluster to join with rollout_backend "ray" (empty: start a local Ray)."""
    demo_planner: str = ""
    """Classic planner whose episodes seed the replay before learning ("" for none; see training/demos.py)."""
    demo_episodes: int = 0
    """Demonstration episodes collected first (they cycle through the training maps like the others)."""
    bc_updates: int = 0
    """Behaviour-cloning updates of the actor on the demonstrations before MR-SAC starts."""
    bc_weight: float = 0.0
    """Weight of the imitation loss kept in every actor update afterwards (0: pure MR-SAC)."""
    init_checkpoint: str = ""
    """Start from this run's checkpoint (a training checkpoint: actor, critics, temperatures, optimisers; or a
    best.pt: the actor alone) instead of fresh weights: how a physics stage continues a kinematic one."""
    seed: int = 0
    encoder_channels: tuple[int, ...] = (16, 32, 32)
    feature_dim: int = 256
    lstm_hidden: int = 256
    head_tconv_channels: tuple[int, ...] = (32, 16, 8)
    """Transposed-conv widths of each actor head (the costliest part: it works at up to 100x100)."""
    head_conv_channels: tuple[int, ...] = (8,)
    distance_features: bool = False
    """Actor heads also see each pixel's distance to their robot and its nearest teammate (ActorConfig)."""

    def __post_init__(self) -> None:
        if self.robots < 1 or self.total_env_steps < 1 or self.batch_size < 1 or self.seq_len < 1:
            raise ValueError(f"invalid SacConfig {self}")
        if self.backend not in ("physics", "kinematic"):
            raise ValueError(f"SacConfig.backend must be 'physics' or 'kinematic', got {self.backend!r}")
        if self.kinematic_scan_mode not in ("rate", "distance"):
            raise ValueError(f"SacConfig.kinematic_scan_mode must be 'rate' or 'distance', got {self.kinematic_scan_mode!r}")
        if self.demo_episodes < 0 or self.bc_updates < 0 or self.bc_weight < 0:
            raise ValueError("SacConfig.demo_episodes, bc_updates and bc_weight must be >= 0")
        if (self.demo_episodes > 0) != bool(self.demo_planner):
            raise ValueError("SacConfig.demo_planner and demo_episodes go together (both set, or neither)")
        if (self.bc_updates or self.bc_weight) and not self.demo_episodes:
            raise ValueError("SacConfig.bc_updates and bc_weight imitate demonstrations: set demo_episodes too")
        if self.rollout_backend not in ("local", "ray"):
            raise ValueError(f"SacConfig.rollout_backend must be 'local' or 'ray', got {self.rollout_backend!r}")

    def training_maps(self) -> tuple[str, ...]:
        return tuple(self.maps) + tuple(f"rooms:{1000 + k}" for k in range(self.procedural_maps))

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}


T = typing.TypeVar("T")


def load_config(path: str | Path, cls: type[T] = SacConfig) -> T:
    """Read a YAML mapping into ``cls``; unknown keys and bad values name the file and the key."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise MjexploreError(f"{path}: cannot read config: {exc.strerror or exc}") from None
    try:
        raw = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark else str(path)
        raise MjexploreError(f"{where}: not valid YAML ({getattr(exc, 'problem', exc)})") from None
    if not isinstance(raw, dict):
        raise MjexploreError(f"{path}: a config must be a mapping of keys to values")
    return config_from_mapping(raw, cls, source=str(path))


def config_from_mapping(raw: dict, cls: type[T], source: str = "config") -> T:
    hints = typing.get_type_hints(cls)
    fields = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(raw) - fields)
    if unknown:
        raise MjexploreError(f"{source}: unknown key {unknown[0]!r}; valid keys: {', '.join(sorted(fields))}")
    kwargs = {}
    for key, value in raw.items():
        tp = hints[key]
        origin = typing.get_origin(tp)
        try:
            if origin is tuple:
                inner = typing.get_args(tp)[0]
                if not isinstance(value, (list, tuple)):
                    value = [value]
                kwargs[key] = tuple(inner(v) for v in value)
            elif tp is bool:
                if not isinstance(value, bool):
                    raise TypeError("expected true or false")
                kwargs[key] = value
            elif tp in (int, float, str):
                if tp is int and isinstance(value, float) and not value.is_integer():
                    raise TypeError("expected an integer")
                kwargs[key] = tp(value)
            else:
                kwargs[key] = value
        except (TypeError, ValueError) as exc:
            raise MjexploreError(f"{source}: key {key!r}: bad value {value!r} ({exc})") from None
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise MjexploreError(f"{source}: {exc}") from None
