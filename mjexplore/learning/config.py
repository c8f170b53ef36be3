"""Typed training configs, read from YAML with every key checked (a typo is an error, not a silent default).

Every field is checked when the config is made, from YAML or in Python: its exact type (``true`` is not an integer,
a list is not a string), finite numbers, its range; a YAML file's maps and planners must also resolve when it is
loaded, so that a bad value fails at once, in one line naming the file, the line, the key and the value, and not
a minute into training.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import yaml

from mjexplore.errors import ConfigKeyError, MjexploreError
from mjexplore.decision.observation import OBS_SIZE
from mjexplore.envs.team import TEAM_EXPLORE, EnvConfig
from mjexplore.policies.networks import CRITIC_HEADS, NORMS
from mjexplore.sim.kinematic import KinematicConfig
from mjexplore.world.builder import MAX_ROBOTS

MAX_SEED = 2**63 - 1


Rule = tuple[Callable[[Any], bool], str]
"""A predicate on a field's (typed) value and what it requires, e.g. ``(lambda v: v > 0, "must be > 0")``."""


def at_least(low: float) -> Rule:
    return (lambda v: v >= low), f"must be >= {low}"


def positive() -> Rule:
    return (lambda v: v > 0), "must be > 0"


def between(low: float, high: float) -> Rule:
    return (lambda v: low <= v <= high), f"must be in [{low}, {high}]"


def one_of(*choices: str) -> Rule:
    return (lambda v: v in choices), "must be one of " + ", ".join(map(repr, choices))


def widths(allow_empty: bool = False) -> Rule:
    need = "a list of widths >= 1" + ("" if allow_empty else ", at least one")
    return (lambda v: (allow_empty or len(v) > 0) and all(w >= 1 for w in v)), f"must be {need}"


def names(allow_empty: bool = False) -> Rule:
    need = "non-empty strings" + ("" if allow_empty else ", at least one")
    return (lambda v: (allow_empty or len(v) > 0) and all(v)), f"must list {need}"


SEED_RULE: Rule = (lambda v: 0 <= v <= MAX_SEED), "must be a non-negative integer below 2**63"

_KINDS = {bool: "true or false", int: "an integer", float: "a finite number", str: "a string"}
_PLURALS = {bool: "true/false values", int: "integers", float: "finite numbers", str: "strings"}


def _scalar(key: str, tp: type, value: Any, shown: Any) -> Any:
    """``value`` as exactly ``tp`` (an int is a float; a bool is neither an int nor a float), or ConfigKeyError."""
    if tp is bool:
        ok = isinstance(value, bool)
    elif tp is int:
        ok = isinstance(value, numbers.Integral) and not isinstance(value, bool)
        value = int(value) if ok else value
    elif tp is float:
        ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
        value = float(value) if ok else value
    elif tp is str:
        ok = isinstance(value, str)
    else:
        return value
    if not ok:
        raise ConfigKeyError(key, f"must be {_KINDS[tp]}", shown)
    return value


def typed_value(key: str, tp: Any, value: Any) -> Any:
    """``value`` checked (and normalised: lists to tuples, ints to floats) against the annotation ``tp``; an
    optional one (``float | None``) takes None or its type."""
    args = typing.get_args(tp)
    if typing.get_origin(tp) in (typing.Union, types.UnionType) and len(args) == 2 and type(None) in args:
        return None if value is None else typed_value(key, next(a for a in args if a is not type(None)), value)
    if typing.get_origin(tp) is tuple:
        inner = typing.get_args(tp)[0]
        if not isinstance(value, (list, tuple)):
            raise ConfigKeyError(key, f"must be a list of {_PLURALS.get(inner, inner)}", value)
        return tuple(_scalar(key, inner, v, value) for v in value)
    return _scalar(key, tp, value, value)


def check_fields(config: Any, rules: dict[str, Rule]) -> None:
    """Type-check every field of the frozen dataclass ``config`` (normalising it in place), then apply ``rules``;
    an error shows the value as given."""
    hints = typing.get_type_hints(type(config))
    for f in dataclasses.fields(config):
        given = getattr(config, f.name)
        value = typed_value(f.name, hints[f.name], given)
        object.__setattr__(config, f.name, value)
        rule = rules.get(f.name)
        if rule is not None and not rule[0](value):
            raise ConfigKeyError(f.name, rule[1], given)


def nested_config(key: str, cls: type, value: Any, base: Any = None) -> Any:
    """``value`` (a ``cls``, or a mapping of its fields, as YAML gives) as a ``cls``: every key and type checked,
    then ``cls``'s own validation; an error names ``key.field`` (so the YAML loader finds the nested line).
    A mapping sets fields of ``base`` (a ``cls``: the owner's default for the field), or of ``cls()`` without."""
    if isinstance(value, cls):
        return value
    if not isinstance(value, dict):
        raise ConfigKeyError(key, f"must be a mapping of {cls.__name__} fields", value)
    hints = typing.get_type_hints(cls)
    fields = [f.name for f in dataclasses.fields(cls) if f.init]
    for k in value:
        if k in getattr(cls, "MOVED", {}):
            *path, name = f"{key}.{cls.MOVED[k]}".split(".")
            written = yaml.safe_dump(_nest(path, {name: value[k]}), default_flow_style=True).strip()
            raise ConfigKeyError(f"{key}.{k}", f"is now {name!r} under {'.'.join(path)!r} (write `{written[1:-1]}`)",
                              value[k])
        if k not in fields:
            raise ConfigKeyError(f"{key}.{k}", f"is unknown; valid keys: {', '.join(sorted(fields))}", value[k])
    kwargs = {}
    for k, v in value.items():  # inf is a value some component fields allow (a disabled limit): cls decides
        if dataclasses.is_dataclass(hints[k]):  # a component's own component, e.g. explore.comm
            kwargs[k] = nested_config(f"{key}.{k}", hints[k], v, None if base is None else getattr(base, k))
            continue
        infinite = hints[k] is float and isinstance(v, float) and math.isinf(v)
        kwargs[k] = v if infinite else typed_value(f"{key}.{k}", hints[k], v)
    try:
        return dataclasses.replace(base, **kwargs) if base is not None else cls(**kwargs)
    except ValueError as exc:  # e.g. "KinematicConfig.scan_mode must be one of ..., got 'x'"
        message = str(exc)
        name = next((f for f in fields if message.startswith(f"{cls.__name__}.{f} ")), None)
        if name is None:
            raise ConfigKeyError(key, f"is not valid ({message})", value) from None
        problem = message.removeprefix(f"{cls.__name__}.{name} ").rsplit(", got ", 1)[0]
        raise ConfigKeyError(f"{key}.{name}", problem, value.get(name, getattr(cls(), name))) from None


def nest_components(config: Any) -> None:
    """Each of a frozen config's ``NESTED`` fields as its component's config: a mapping (as YAML gives) sets the
    fields of that field's default, every key and type checked (`nested_config`)."""
    defaults = {f.name: f.default_factory() for f in dataclasses.fields(config) if f.name in config.NESTED}
    for key, cls in config.NESTED.items():
        object.__setattr__(config, key, nested_config(key, cls, getattr(config, key), defaults[key]))


def procedural_maps_list(n: int) -> list[str]:
    """``n`` procedural training maps, alternating ``rooms:`` and ``maze:`` with seeds from 10000 (never a map of
    the report, whose procedural maps have seeds below 10000)."""
    return [f"{'rooms' if k % 2 == 0 else 'maze'}:{10000 + k}" for k in range(n)]


def check_references(config: Any) -> None:
    """Resolve the maps (``MAP_KEYS``) and planners (``PLANNER_KEYS``) a config names: a typo fails now.

    Raises:
        ConfigKeyError: naming the key and the value that does not resolve.
    """
    from mjexplore.maps.catalog import resolve_map

    for key in getattr(config, "MAP_KEYS", ()):
        value = getattr(config, key)
        for name in value if isinstance(value, tuple) else (value,):
            if name:
                try:
                    resolve_map(name)
                except (MjexploreError, ValueError, OSError) as exc:
                    raise ConfigKeyError(key, f"names a map that cannot be loaded ({exc})", name) from None
    for key in getattr(config, "PLANNER_KEYS", ()):
        name = getattr(config, key)
        if name:
            from mjexplore.policies.registry import make_selector

            try:
                make_selector(name)
            except (MjexploreError, ValueError) as exc:
                raise ConfigKeyError(key, f"names no planner ({exc})", name) from None


@dataclass(frozen=True)
class SacConfig:
    """MR-SAC training run (paper section 4, Algorithm 1)."""

    MAP_KEYS: ClassVar[tuple[str, ...]] = ("maps", "validation_map")
    PLANNER_KEYS: ClassVar[tuple[str, ...]] = ("demo_planner",)

    maps: tuple[str, ...] = ("tiny/four_rooms",)
    """Training maps (bundled names or files); episodes cycle through them."""
    procedural_rooms: int = 0
    """Also cycle through this many procedural room layouts, rooms:1000, rooms:1001, ... (the shipped teachers'
    maps; not `procedural_maps_list`, which the imitation and DME-DRL runs use)."""
    validation_map: str = "tiny/two_rooms"
    """Map of the periodic evaluation (completion time)."""
    robots: int = 3
    env: EnvConfig = field(default_factory=lambda: TRAINING_ENV)
    """Every episode's team env (YAML: a mapping, e.g. ``env: {explore: {backend: event, time_limit_s: 900}}``): its
    missions (``explore``: the backend and its options, comm, the time limit), the decision cap, the reward. Its maps and robots are the run's
    (``maps``, ``robots``). See `TRAINING_ENV` for where its defaults differ from `EnvConfig`'s."""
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
    overlap_rollouts: bool = False
    """The workers collect round r + 1 while the learner makes round r's updates, acting with the weights from
    before those updates (one round behind): the learner and the rollout workers run at once. The same seed
    gives the same run with or without workers, and a resumed run goes on as an uninterrupted one would."""
    rollout_backend: str = "local"
    """"local" worker processes, or "ray": ``rollout_workers`` Ray actors (on a local Ray, or a cluster)."""
    ray_address: str = ""
    """Ray cluster to join with rollout_backend "ray" (empty: start a local Ray)."""
    demo_planner: str = ""
    """Classic planner whose episodes seed the replay before learning ("" for none; see mjexplore/learning/demos.py)."""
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
    stored_hidden: bool = False
    """Start the actor's LSTM in each training window from the state it acted in (stored with the episode)
    instead of from zeros: the actor carries its state through a whole episode when it acts."""
    critic_head: str = "scalar"
    """"scalar" (the paper's critic) or "pixel" (per-robot Q maps: Q of the policy's distributions is exact;
    `mjexplore.policies.networks.CriticConfig.head`)."""
    critic_shared_head: bool = False
    """With ``critic_head: pixel``: one upsampling head for every robot's Q map (`CriticConfig.shared_head`)."""
    norm: str = "batch"
    """The actor's and critics' encoder normalisation: "batch", "layer" or "none"
    (`mjexplore.policies.networks.NORMS`; batch norm biases an off-policy critic's TD targets)."""
    device: str = "cpu"
    """Where the learner's networks and batches live: "cpu", "cuda", or "auto" (CUDA when torch sees a GPU).
    Rollouts and checkpoints stay on the CPU."""
    torch_threads: int = 0
    """Threads of the learner's torch ops (``torch.set_num_threads``); 0 leaves torch's default (one per core).
    1 when a rollout worker has the other core."""
    channels_last: bool = True
    """Conv stacks in the channels-last layout (oneDNN's fast one on CPU); the same values up to float rounding."""

    RULES: ClassVar[dict[str, Rule]] = {
        "maps": names(allow_empty=True), "procedural_rooms": at_least(0), "validation_map": ((lambda v: v != ""), "must name a map"),
        "robots": between(1, MAX_ROBOTS),
        "total_env_steps": at_least(1), "buffer_episodes": at_least(1), "batch_size": at_least(1),
        "seq_len": at_least(1), "learning_starts": at_least(0), "updates_per_step": positive(), "gamma": between(0, 1),
        "tau": ((lambda v: 0 < v <= 1), "must be in (0, 1]"), "lr_actor": positive(), "lr_critic": positive(),
        "lr_alpha": positive(), "init_alpha": positive(), "target_entropy_ratio": between(0, 1),
        "norm": one_of(*NORMS), "critic_head": one_of(*CRITIC_HEADS), "reward_scale": positive(), "grad_clip": positive(), "checkpoint_every": at_least(1),
        "eval_every": at_least(0), "eval_episodes": at_least(1), "rollout_workers": at_least(0),
        "episodes_per_round": at_least(1), "rollout_backend": one_of("local", "ray"), "demo_episodes": at_least(0),
        "bc_updates": at_least(0), "bc_weight": at_least(0), "seed": SEED_RULE, "encoder_channels": widths(),
        "feature_dim": at_least(1), "lstm_hidden": at_least(1), "head_tconv_channels": widths(),
        "head_conv_channels": widths(allow_empty=True), "device": one_of("auto", "cpu", "cuda"),
        "torch_threads": at_least(0),
    }

    NESTED: ClassVar[dict[str, type]] = {"env": EnvConfig}
    """Fields that hold a component's own config (given as a mapping in YAML and in stored configs)."""
    RUN_OWNED: ClassVar[tuple[str, ...]] = ("maps", "robots", "map_order")
    """``env`` fields the run sets (its own ``maps`` in turn, its ``robots``): not given, not stored."""
    RENAMED: ClassVar[dict[str, str]] = {
        **{k: f"env.explore.{k}" for k in ("backend", "kinematic", "event", "time_limit_s")},
        "comm_success": "env.explore.comm.success_prob", "max_decisions": "env.max_decisions", "reward": "env.reward",
        "explore_bonus_s": "env.explore_bonus_s", "procedural_maps": "procedural_rooms",
        "kinematic_scan_mode": "env.explore.kinematic.scan_mode",
        "kinematic_scan_distance_m": "env.explore.kinematic.scan_distance_m"}
    """Keys of older configs (checkpoints store theirs) and the nested field each became."""


    def __post_init__(self) -> None:
        for key, cls in self.NESTED.items():
            object.__setattr__(self, key, nested_config(key, cls, getattr(self, key), TRAINING_ENV))
        for name in self.RUN_OWNED:
            if getattr(self.env, name) != getattr(TRAINING_ENV, name):
                raise ConfigKeyError(f"env.{name}", "is the run's (its top-level 'maps' and 'robots', maps in turn)",
                                  getattr(self.env, name))
        if self.env.obs_size != OBS_SIZE:
            raise ConfigKeyError("env.obs_size", f"is the networks' input, {OBS_SIZE} px", self.env.obs_size)
        check_fields(self, self.RULES)
        if not self.training_maps():
            raise ConfigKeyError("maps", "must name at least one map (or set procedural_rooms)", self.maps)
        if (self.demo_episodes > 0) != bool(self.demo_planner):
            raise ConfigKeyError("demo_planner", "and demo_episodes go together (both set, or neither)",
                              self.demo_planner)
        if (self.bc_updates or self.bc_weight) and not self.demo_episodes:
            raise ConfigKeyError("bc_updates" if self.bc_updates else "bc_weight",
                              "imitates demonstrations: set demo_episodes too", self.bc_updates or self.bc_weight)
        if OBS_SIZE >> len(self.encoder_channels) < 1:
            raise ConfigKeyError("encoder_channels", f"has too many blocks to halve a {OBS_SIZE} px map",
                              self.encoder_channels)
        if len(self.head_tconv_channels) < len(self.encoder_channels):
            raise ConfigKeyError("head_tconv_channels", f"needs at least one width per encoder block "
                              f"({len(self.encoder_channels)})", self.head_tconv_channels)
        if self.critic_shared_head and self.critic_head != "pixel":
            raise ConfigKeyError("critic_shared_head", "needs critic_head: pixel", self.critic_shared_head)

    def training_maps(self) -> tuple[str, ...]:
        return tuple(self.maps) + tuple(f"rooms:{1000 + k}" for k in range(self.procedural_rooms))

    def to_dict(self) -> dict:
        out = _lists(dataclasses.asdict(self))
        for name in self.RUN_OWNED:
            del out["env"][name]
        return out

    def episode_env(self, map_spec: str | None = None) -> EnvConfig:
        """The team env of a training episode (on the training maps) or of an evaluation on ``map_spec``."""
        return dataclasses.replace(self.env, maps=(map_spec,) if map_spec else self.training_maps(), robots=self.robots)

    @classmethod
    def stored_dict(cls, stored: dict) -> dict:
        """A config dict stored by any version (a checkpoint's ``sac_config``, a run's config.json) in today's
        shape: older keys moved to their nested field, keys added since read as defaults."""
        stored = dict(stored)
        if isinstance(stored.get("env"), dict):
            stored["env"] = _renamed(dict(stored["env"]), EnvConfig.MOVED)
        out = cls().to_dict()
        merge_into(out, _renamed(stored, cls.RENAMED))
        return out


TRAINING_ENV = EnvConfig(explore=dataclasses.replace(TEAM_EXPLORE, backend="kinematic", time_limit_s=300.0,
                                                     kinematic=KinematicConfig(scan_distance_m=0.25)),
                         max_decisions=80, invalid_action="raise")
"""`SacConfig.env`'s defaults: the kinematic backend (scanning every 0.25 m in "distance" mode, as the shipped
checkpoints were trained; `KinematicConfig`'s own default is 1 m), 300 s and 80 decisions an episode, and an
off-mask action raises (the actor samples inside the mask: one outside it is a bug)."""


def changed_keys(saved: dict, now: dict, prefix: str = "") -> list[str]:
    """The keys whose values differ between two stored configs, nested ones as ``outer.inner``."""
    out = []
    for k in sorted(saved.keys() | now.keys()):
        a, b = saved.get(k), now.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            out += changed_keys(a, b, f"{prefix}{k}.")
        elif a != b:
            out.append(prefix + k)
    return out


def _lists(value: Any) -> Any:
    """``value`` with tuples as lists at any depth (as JSON stores them), so that stored and live configs compare."""
    if isinstance(value, dict):
        return {k: _lists(v) for k, v in value.items()}
    return [_lists(v) for v in value] if isinstance(value, (tuple, list)) else value


def _renamed(stored: dict, renamed: dict[str, str]) -> dict:
    """``stored`` with each old key of ``renamed`` moved to its nested place (``a.b.c``), merged with what is there."""
    out = {k: v for k, v in stored.items() if k not in renamed}
    for key in sorted(stored.keys() & renamed.keys()):
        *path, name = renamed[key].split(".")
        merge_into(out, _nest(path, {name: stored[key]}))
    return out


def _nest(path: list[str], value: dict) -> dict:
    for key in reversed(path):
        value = {key: value}
    return value


def merge_into(base: dict, update: dict) -> None:
    """``update`` into ``base`` in place, mappings merged key by key at any depth."""
    for k, v in update.items():
        if isinstance(v, dict) and isinstance(base.get(k), dict):
            merge_into(base[k], v)
        else:
            base[k] = v


T = typing.TypeVar("T")


def load_config(path: str | Path, cls: type[T] = SacConfig) -> T:
    """Read a YAML mapping into ``cls``, every key checked and its maps and planners resolved.

    Raises:
        MjexploreError: one line naming the file, the line, the key and the value.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise MjexploreError(f"{path}: cannot read config: {exc.strerror or exc}") from None
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        raw = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark else str(path)
        raise MjexploreError(f"{where}: not valid YAML ({getattr(exc, 'problem', exc)})") from None
    if not isinstance(raw, dict):
        raise MjexploreError(f"{path}: a config must be a mapping of keys to values")
    lines = _key_lines(node, path)
    config = config_from_mapping(raw, cls, source=str(path), lines=lines)
    try:
        check_references(config)
    except ConfigKeyError as exc:
        raise _located(exc, str(path), lines) from None
    return config


def _key_lines(node: Any, path: Path, prefix: str = "") -> dict[str, int]:
    """The line of every key of a YAML mapping node, nested keys as ``outer.inner``; a key given twice is an error."""
    lines: dict[str, int] = {}
    for key_node, value_node in node.value if isinstance(node, yaml.MappingNode) else ():
        if isinstance(key_node, yaml.ScalarNode):
            key, line = prefix + key_node.value, key_node.start_mark.line + 1
            if key in lines:
                raise MjexploreError(f"{path}:{line}: key {key!r} given twice (first on line {lines[key]})")
            lines[key] = line
            lines |= _key_lines(value_node, path, f"{key}.")
    return lines


def _located(exc: ConfigKeyError, source: str, lines: dict[str, int]) -> MjexploreError:
    parts = exc.key.split(".")
    # A nested key's own line, else that of the nearest mapping holding it.
    line = next((lines[k] for k in (".".join(parts[:j]) for j in range(len(parts), 0, -1)) if k in lines), None)
    return MjexploreError(f"{source}{'' if line is None else f':{line}'}: {exc}")


def config_from_mapping(raw: dict, cls: type[T], source: str = "config", lines: dict[str, int] | None = None) -> T:
    """``cls`` from a mapping of its fields; an error names ``source`` (and the key's line, from ``lines``)."""
    lines = lines or {}
    hints = typing.get_type_hints(cls)
    fields = [f.name for f in dataclasses.fields(cls) if f.init]
    unknown = [k for k in raw if k not in fields]
    if unknown:
        line = lines.get(str(unknown[0]))
        renamed = getattr(cls, "RENAMED", {}).get(unknown[0])
        if renamed:
            *path, name = renamed.split(".")
            written = yaml.safe_dump(_nest(path, {name: raw[unknown[0]]}), default_flow_style=True).strip()
            under = f" under {'.'.join(path)!r}" if path else ""
            raise MjexploreError(f"{source}{'' if line is None else f':{line}'}: key {unknown[0]!r} is now {name!r}"
                                 f"{under} (write `{written[1:-1]}`)")
        raise MjexploreError(f"{source}{'' if line is None else f':{line}'}: unknown key {unknown[0]!r}; valid keys: "
                             f"{', '.join(sorted(fields))}")
    try:
        kwargs = {key: typed_value(key, hints[key], value) for key, value in raw.items()}
        if hasattr(cls, "RULES"):  # it checks (and normalises) its own fields: keep the values as written for errors
            kwargs = dict(raw)
        return cls(**kwargs)
    except ConfigKeyError as exc:
        raise _located(exc, source, lines) from None
    except ValueError as exc:
        raise MjexploreError(f"{source}: {exc}") from None
