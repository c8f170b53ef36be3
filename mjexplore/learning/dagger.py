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
is), stored once (``"shared": true``; `load_students` hands it to every robot); else one per robot (paper).

Per iteration k: collect ``episodes_per_iteration`` episodes on the training maps (beta = beta0 * decay^k),
append their labelled decisions to ``data/iter_k.npz`` (atomic), train ``epochs_per_iteration`` passes over the
whole dataset (truncated backpropagation through time over every robot's decision sequences, as
`mjexplore.learning.distill` trains), evaluate the students alone on the validation maps, log a row, save
``checkpoint.pt`` (and ``best.pt`` on the lowest validation completion time) and the iteration's weights as
``iterations/it_NNN.pt``, so that a later, larger evaluation can choose among them (a few validation missions do
not rank iterations). ``--resume`` continues after the last checkpoint; a chunk written before an interruption is
reused, not collected again.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar

import numpy as np
import torch

from mjexplore.decision.candidates import LocalCandidates
from mjexplore.decision.observation import N_MAP_LAYERS
from mjexplore.decision.selectors.base import Goal, GoalSelector, RobotView
from mjexplore.errors import MjexploreError
from mjexplore.fileio import atomic_write_json, refuse_nonempty_run_folder, sha256_file
from mjexplore.learning.config import (SEED_RULE, ConfigKeyError, Rule, at_least, between, check_fields, load_config,
                                       names, nest_components, one_of, positive, procedural_maps_list, widths)
from mjexplore.learning.csvlog import append_rows, trim_rows
from mjexplore.learning.dagger_missions import Mission, MissionRunner
from mjexplore.learning.distill import plan_windows, window_loss
from mjexplore.learning.imitation_data import (LABEL_STREAM, N_FEATURES, REHEARSE_STREAM, Decision, ImitationData,
                                               chunk_arrays, load_chunk, save_chunk, soft_label)
from mjexplore.learning.rollout import VALIDATION_SEED_OFFSET, episode_seed
from mjexplore.learning.sac import resolve_device
from mjexplore.mission.runner import ExploreConfig
from mjexplore.policies.checkpoint import STUDENT_FORMAT, load_checkpoint, save_checkpoint
from mjexplore.policies.networks import NORMS, ActorConfig
from mjexplore.policies.planners import StudentPlanner
from mjexplore.policies.registry import make_selector
from mjexplore.policies.student import Student, StudentConfig

if TYPE_CHECKING:
    from mjexplore.learning.teacher_dagger import TeacherNets

    Networks = StudentNets | TeacherNets


@dataclass(frozen=True)
class TeacherNet:
    """The actor's widths (`ActorConfig`; the team size and the feature layers come from the run)."""

    encoder_channels: tuple[int, ...] = (8, 16, 16)
    feature_dim: int = 64
    lstm_hidden: int = 64
    head_tconv_channels: tuple[int, ...] = (8, 8, 4)
    head_conv_channels: tuple[int, ...] = ()
    distance_features: bool = True
    norm: str = "layer"

    RULES: ClassVar[dict[str, Rule]] = {
        "encoder_channels": widths(), "feature_dim": at_least(1), "lstm_hidden": at_least(1),
        "head_tconv_channels": widths(), "head_conv_channels": widths(allow_empty=True), "norm": one_of(*NORMS),
    }

    def __post_init__(self) -> None:
        check_fields(self, self.RULES)

    def actor_config(self, n_robots: int) -> ActorConfig:
        return ActorConfig(n_robots=n_robots, encoder_channels=tuple(self.encoder_channels),
                           feature_dim=self.feature_dim, lstm_hidden=self.lstm_hidden,
                           head_tconv_channels=tuple(self.head_tconv_channels),
                           head_conv_channels=tuple(self.head_conv_channels),
                           distance_features=self.distance_features, norm=self.norm, n_feature_layers=N_FEATURES)


CHECKPOINT = "checkpoint.pt"
BEST = "best.pt"
ITERATIONS = "iterations"
LOG = "dagger_log.csv"
NETWORKS = ("students", "teacher")
DATA = "data"
LOG_FIELDS = ["iteration", "beta", "samples", "episodes", "collect_completion_s", "train_loss", "train_accuracy",
              "updates", "val_completion_s", "val_completed", "expert_val_completion_s", "best_iteration",
              "collect_s", "train_s", "validate_s", "wall_time_s"]
_RESUMABLE_CHANGES = ("iterations", "device", "validate_expert", "workers")
"""Config keys a resumed run may change."""
_RUN_FILES = (DATA, "config.json", "expert_validation.json", ITERATIONS, BEST, LOG)
"""What a run writes before its first checkpoint (its first iteration's weights, best.pt and log row come just
before it): a fresh start in a folder holding only these continues it."""
_ADDED_FIELDS = {"init_teacher": None, "label_fraction": 1.0, "soft_label_tau_s": 0.0, "rehearse": None,
                 "label_first_decisions": 0, "rehearse_share": 1.0,
                 "network": "students", "teacher": json.loads(json.dumps(dataclasses.asdict(TeacherNet())))}
"""Config fields added after runs were stored, at the values that keep those runs' behaviour."""


@dataclass(frozen=True)
class DaggerConfig:
    """A DAgger run: expert, worlds, schedule, students."""

    MAP_KEYS: ClassVar[tuple[str, ...]] = ("maps", "validation_maps")
    PLANNER_KEYS: ClassVar[tuple[str, ...]] = ("expert",)

    maps: tuple[str, ...] = ("room-32-32-4", "maze-32-32-2", "random-32-32-10")
    """Training maps, taken in turn by the collected episodes."""
    procedural_maps: int = 0
    """Adds this many procedural maps, alternating ``rooms:`` and ``maze:`` with seeds from 10000."""
    robots: int = 3
    expert: str = "infogain"
    """The labelling planner, as ``--planner`` names it (``infogain:G,D,C`` for other weights); one that decides
    robot by robot (a joint planner labels no single robot's decision)."""
    explore: ExploreConfig = field(default_factory=lambda: ExploreConfig(backend="event"))
    """The missions of collection and validation (YAML: a mapping of the fields to change, e.g. ``explore:
    {comm: {success_prob: 0.6}}``); by default the event world and the comm model's 80 % links."""
    iterations: int = 8
    episodes_per_iteration: int = 12
    beta0: float = 1.0
    """Probability that the expert's goal is executed in iteration 0 (1: behaviour cloning)."""
    beta_decay: float = 0.5
    """beta of iteration k: beta0 * beta_decay ** k."""
    epochs_per_iteration: int = 2
    """Passes over all the labels so far after each iteration's collection."""
    batch_size: int = 16
    """Parallel decision sequences (lanes) per update."""
    seq_len: int = 16
    """Decisions per lane per update (truncated backpropagation through time)."""
    lr: float = 1e-3
    """Adam's learning rate."""
    variant: int = 6
    """Table 1's student network (sets ``student``'s c1, rnn, tc, c2)."""
    student: StudentConfig = field(default_factory=StudentConfig)
    """Sizes Table 1 leaves open (YAML: a mapping, e.g. ``student: {fc_dim: 32}``); the layer counts come from
    ``variant``, the input channels from ``robots`` and the feature layers."""
    shared: bool = True
    """One network for every robot (else one per robot, as the paper distils)."""
    validation_maps: tuple[str, ...] = ("rooms:1999",)
    validation_episodes: int = 2
    """Episodes per validation map, each with its own seed."""
    seed: int = 0
    """Seeds the students' weights, the episodes, the expert/student mixing and the training order."""
    device: str = "cpu"
    """Where the students train and act: "cpu", "cuda" or "auto"."""
    workers: int = 1
    """Processes that run an iteration's missions side by side (`mjexplore.learning.dagger_missions`); the run's
    results do not depend on it."""
    init_students: str | None = None
    """A student checkpoint (the same variant, sizes, team size and sharing) whose weights the run starts from
    instead of random ones: DAgger with another expert then fine-tunes them on their own states."""
    init_teacher: str | None = None
    """For ``network: teacher``: an MR-SAC checkpoint of this run's actor config (a teacher DAgger run's
    ``best.pt``) whose weights the run starts from, so that a costlier expert fine-tunes it on its own states."""
    label_fraction: float = 1.0
    """Share of the students' decisions the expert labels (each drawn at random; the expert's own executed
    decisions are always labelled). An expensive expert's budget then buys more episodes, hence more varied
    states; unlabelled decisions still step the recurrent state. Below 1 only for an expert whose choices do
    not depend on the calls it missed (`GoalSelector.stateless`)."""
    label_first_decisions: int = 0
    """Only each robot's first this many decisions of a mission may be labelled (``label_fraction`` of them),
    where a rollout expert's choices part most from the students' (the opening split of the team); 0: every
    decision. A decision counts where the students had candidates (a sample's ``step``). The expert's own
    executed decisions are labelled all the same; an expert that is not `stateless` is still asked at every
    decision, its later answers unused."""
    soft_label_tau_s: float = 0.0
    """With an expert that scores its candidates by completion time (``rollout:K,end``): each label also spreads
    over the candidates rolled out, the student's own choice among them, as a softmax of minus their completion
    times at this temperature (s), so that a near-tie teaches little and a costly choice much. 0: hard labels.
    The student's choice being a candidate, the hard label (and the expert's goal where it drives) may be it; it
    costs one more rollout where it is not among the base's top K."""
    rehearse: str | None = None
    """A DAgger run folder (the same team size) whose labelled decisions join every iteration's training set, so
    that a fine-tune by another expert keeps what the students learned from their first one."""
    rehearse_share: float = 1.0
    """Share of the rehearsed run's labels kept (drawn once from ``seed``); the rest stay in their sequences
    unlabelled, stepping the recurrent state, so that a few hundred new labels are not outweighed by thousands of
    rehearsed ones."""
    validate_expert: bool = True
    """Score the expert on the validation runs too, once per run, as the log's reference (off for an expert
    whose missions cost many student missions: the log's column is then empty)."""
    network: str = "students"
    """What learns: "students" (Table 1's networks, one robot each) or "teacher" (the MR-SAC actor deciding for
    the whole team from the merged map, `mjexplore.learning.teacher_dagger`; meant for ``explore: {comm: {full:
    true}}``, as the teacher runs)."""
    teacher: TeacherNet = field(default_factory=TeacherNet)
    """The teacher's widths (YAML: a mapping, e.g. ``teacher: {lstm_hidden: 128}``)."""

    NESTED: ClassVar[dict[str, type]] = {"explore": ExploreConfig, "student": StudentConfig, "teacher": TeacherNet}
    RULES: ClassVar[dict[str, Rule]] = {
        **{k: at_least(1) for k in ("robots", "workers", "iterations", "episodes_per_iteration",
                                    "epochs_per_iteration", "batch_size", "seq_len", "validation_episodes")},
        "procedural_maps": at_least(0), "label_first_decisions": at_least(0),
        "beta0": between(0, 1), "beta_decay": between(0, 1), "lr": positive(), "variant": between(1, 12),
        "label_fraction": ((lambda v: 0 < v <= 1), "must be in (0, 1]"),
        "rehearse_share": ((lambda v: 0 < v <= 1), "must be in (0, 1]"),
        "soft_label_tau_s": ((lambda v: 0 <= v < math.inf), "must be a finite number >= 0"),
        "device": one_of("cpu", "cuda", "auto"), "seed": SEED_RULE, "network": one_of(*NETWORKS),
        "maps": names(allow_empty=True), "validation_maps": names(),
    }

    def __post_init__(self) -> None:
        nest_components(self)
        check_fields(self, self.RULES)
        if not self.training_maps():
            raise ConfigKeyError("maps", "must name at least one map (or set procedural_maps)", self.maps)
        try:
            expert = make_selector(self.expert)
        except MjexploreError as exc:
            raise ConfigKeyError("expert", f"names no planner ({exc})", self.expert) from None
        if expert.joint:
            raise ConfigKeyError("expert", "decides for the whole team; imitation needs a per-robot planner",
                                 self.expert)
        if self.soft_label_tau_s > 0 and getattr(expert, "margin_s", 0.0) > 0:
            raise ConfigKeyError("soft_label_tau_s", "must be 0 with an expert that keeps its base's choice within a "
                                 f"margin ({self.expert!r}): soft labels spread over every score",
                                 self.soft_label_tau_s)
        if self.soft_label_tau_s > 0 and getattr(expert, "horizon_s", None) != math.inf:
            raise ConfigKeyError("soft_label_tau_s", "needs an expert that scores its candidates in seconds "
                                 f"(rollout:K,end), not {self.expert!r}", self.soft_label_tau_s)
        if expert.needs_students:
            if self.network == "teacher":
                raise ConfigKeyError("expert", "continues with the students: it labels students, not a teacher",
                                     self.expert)
            if self.validate_expert:
                raise ConfigKeyError("validate_expert", f"must be false for expert {self.expert!r}: it continues "
                                     "with the students, so it cannot run alone", self.validate_expert)
        if self.rehearse_share < 1 and self.rehearse is None:
            raise ConfigKeyError("rehearse_share", "needs a run to rehearse (rehearse: RUN)", self.rehearse_share)
        if self.network == "teacher":
            for key, unchanged in (("soft_label_tau_s", 0.0), ("rehearse", None), ("init_students", None)):
                if getattr(self, key) != unchanged:
                    raise ConfigKeyError(key, "is for students: a teacher run takes hard labels from its expert "
                                         "alone", getattr(self, key))
            if self.robots < 2:
                raise ConfigKeyError("robots", "must be at least 2 for a teacher (it decides for a team)", self.robots)
            if expert.needs_mission and not self.explore.comm.full:
                raise ConfigKeyError("expert", "simulates the mission ahead, whose copies hear the teacher's earlier "
                                     "labels only with full communication (explore: {comm: {full: true}})",
                                     self.expert)
        elif self.init_teacher is not None:
            raise ConfigKeyError("init_teacher", "is for a teacher run (network: teacher); students start from "
                                 "init_students", self.init_teacher)
        if self.label_fraction < 1 and not expert.stateless:
            raise ConfigKeyError("label_fraction", f"must be 1 for expert {self.expert!r}: its choices depend on "
                                 "every call (a random stream or a recurrent state)", self.label_fraction)
        if self.label_first_decisions and self.network == "teacher":
            raise ConfigKeyError("label_first_decisions", "is for students: a teacher run labels the team's "
                                 "decisions by label_fraction alone", self.label_first_decisions)

    def to_dict(self) -> dict:
        """Plain JSON values (tuples as lists, at every depth), as a checkpoint stores them."""
        return json.loads(json.dumps(dataclasses.asdict(self)))

    def training_maps(self) -> list[str]:
        return list(self.maps) + procedural_maps_list(self.procedural_maps)

    def student_config(self) -> StudentConfig:
        try:
            layers = StudentConfig.table1(self.variant)
            return dataclasses.replace(self.student, c1=layers.c1, rnn=layers.rnn, tc=layers.tc, c2=layers.c2,
                                       n_obs_channels=N_MAP_LAYERS + self.robots, n_feature_layers=N_FEATURES)
        except ValueError as exc:
            raise MjexploreError(f"student variant {self.variant}: {exc}") from None

    def torch_device(self) -> torch.device:
        return resolve_device(self.device)

    def collection_key(self) -> dict:
        """What a collected chunk depends on: the config less what a resumed run may change."""
        return {k: v for k, v in self.to_dict().items() if k not in _RESUMABLE_CHANGES}


def read_config(path: str | Path) -> DaggerConfig:
    return load_config(path, DaggerConfig)


# ------------------------------------------------------------------------------------------------ collection
class DaggerSelector(GoalSelector):
    """Executes the expert's goal with probability ``beta``, else the students'; records every decision at which
    the students' recurrent state steps, labelled with the expert's pixel on the robot's own candidates."""

    name = "dagger"
    uses_info_gain = True

    def __init__(self, expert: GoalSelector, students: StudentPlanner, beta: float, rng: np.random.Generator,
                 episode: int, label_fraction: float = 1.0, seed: int = 0, soft_label_tau_s: float = 0.0,
                 label_first_decisions: int = 0):
        self.expert, self.students, self.beta, self.mix, self.episode = expert, students, beta, rng, episode
        self.label_fraction, self.soft_label_tau_s = label_fraction, soft_label_tau_s
        self.label_first_decisions = label_first_decisions
        self.label_draws = np.random.default_rng([seed, LABEL_STREAM])  # apart from the mixing draws
        self.privileged = expert.privileged  # the expert may see the true map; the students never do
        self.claim_radius_m = students.claim_radius_m = expert.claim_radius_m
        if expert.needs_students:
            expert.bind_students(students)
        self.decisions: list[Decision] = []
        self._steps: list[int] = []

    def reset(self, n_robots: int, rng: np.random.Generator) -> None:
        super().reset(n_robots, rng)
        self.expert.reset(n_robots, rng)
        self.students.reset(n_robots, rng)
        self._steps = [0] * n_robots

    def decision_number(self, robot: int) -> int:
        """How many decisions of this mission ``robot``'s students have recorded (the next one's ``step``)."""
        return self._steps[robot]

    def bind_truth(self, free: np.ndarray) -> None:
        self.expert.bind_truth(free)

    def bind_exploration(self, exp) -> None:
        self.expert.bind_exploration(exp)

    def choose(self, view: RobotView) -> Goal | None:
        cand = self.students.candidates(view)
        mine = self.students.goal_from(view, cand)
        expert_drives = self.mix.random() < self.beta
        eligible = not self.label_first_decisions or self.decision_number(view.index) < self.label_first_decisions
        labelled = expert_drives or (eligible and (self.label_fraction >= 1
                                                   or self.label_draws.random() < self.label_fraction))
        if not labelled and not self.expert.stateless:
            self.expert.choose(view)  # its state steps with every decision, as when all are labelled
        soft = None
        if labelled and (self.soft_label_tau_s > 0 or self.expert.needs_students):
            theirs, scored = self.expert.scored_choice(view, mine)  # the students' own choice is a candidate
            if self.soft_label_tau_s > 0:
                soft = soft_label([(expert_pixel(cand, g), s) for g, s in scored], self.soft_label_tau_s)
        else:
            theirs = self.expert.choose(view) if labelled else None
        if cand.pixel_to_frontier:  # the students acted (and stepped their state): a sample, weighted 0 without a label
            self.decisions.append(Decision.of(cand, expert_pixel(cand, theirs) if labelled else None, view.index,
                                              self.episode, self._steps[view.index], soft))
            self._steps[view.index] += 1
        return theirs if expert_drives else mine


def expert_pixel(cand: LocalCandidates, goal: Goal | None) -> int | None:
    """The flat pixel of the expert's goal on the robot's candidates (its own pixel for "stay" where the mask
    allows it); None when the label has no pixel the student may choose."""
    size = cand.obs.size
    if goal is None or goal.frontier is None:
        return cand.own_pixel if cand.mask[cand.own_pixel] else None
    r, c = cand.obs.frontier_px[goal.frontier]
    px = int(r * size + c)
    return px if cand.mask[px] else None


def collect(config: DaggerConfig, iteration: int, nets: Networks,
            runner: MissionRunner | None = None) -> tuple[list[Decision], list[float]]:
    """Iteration ``iteration``'s episodes: their decisions and completion times."""
    beta = config.beta0 * config.beta_decay ** iteration
    maps = config.training_maps()
    gids = [iteration * config.episodes_per_iteration + e for e in range(config.episodes_per_iteration)]
    missions = [Mission("collect", maps[g % len(maps)], episode_seed(config.seed, g), g, beta) for g in gids]
    outcomes = (runner or MissionRunner(config, 1, make_networks)).run(nets, missions)
    return [d for o in outcomes for d in o.decisions], [o.completion_s for o in outcomes]


def validate(nets: Networks | None, config: DaggerConfig, runner: MissionRunner | None = None) -> dict:
    """Mean completion time (unfinished: the time limit) and completed fraction over the validation runs of the
    networks (None: of the expert)."""
    kind = "expert" if nets is None else "networks"
    missions = [Mission(kind, m, episode_seed(config.seed + VALIDATION_SEED_OFFSET, e))
                for m in config.validation_maps for e in range(config.validation_episodes)]
    outcomes = (runner or MissionRunner(config, 1, make_networks)).run(nets, missions)
    return {"completion_s": float(np.mean([o.completion_s for o in outcomes])),
            "completed": float(np.mean([o.completed for o in outcomes]))}


# -------------------------------------------------------------------------------------------------- training
def train_epoch(students: list[Student], data: ImitationData, config: DaggerConfig, optimizer,
                rng: np.random.Generator) -> tuple[float, float, int]:
    """One pass over every decision sequence; returns (mean loss, accuracy, updates). Samples of weight 0 step
    the recurrent state but carry no loss."""
    groups = [list(range(config.robots))] if len(students) == 1 else [[i] for i in range(config.robots)]
    weight = data.arrays["weight"] > 0
    plans = [[w._replace(valid=w.valid & weight[w.index])
              for w in plan_windows(data.sequences(g), config.batch_size, config.seq_len, rng)] for g in groups]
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


class StudentNets:
    """The students as DAgger trains them: one shared network, or one per robot."""

    format = STUDENT_FORMAT

    def __init__(self, config: DaggerConfig, device: torch.device):
        self.config = config
        self.student_config = config.student_config()
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(config.seed)
            n_nets = 1 if config.shared else config.robots
            self.students = [Student(self.student_config).to(device) for _ in range(n_nets)]
        for s in self.students:
            s.eval()
        self.modules = self.students
        self.team = self.students * config.robots if config.shared else self.students

    def acting(self) -> StudentPlanner:
        return StudentPlanner(students=self.team, commit=False)

    def collector(self, expert: GoalSelector, beta: float, rng: np.random.Generator, episode: int,
                  seed: int) -> DaggerSelector:
        c = self.config
        return DaggerSelector(expert, self.acting(), beta, rng, episode, c.label_fraction, seed, c.soft_label_tau_s,
                              c.label_first_decisions)

    def train_epoch(self, data: ImitationData, optimizer, rng: np.random.Generator) -> tuple[float, float, int]:
        return train_epoch(self.students, data, self.config, optimizer, rng)

    def payload(self) -> dict:
        """What loads as any student checkpoint (`mjexplore.policies.checkpoint.load_students`)."""
        c = self.config
        states = [{k: v.detach().cpu().clone() for k, v in s.state_dict().items()} for s in self.students]
        return {"format": STUDENT_FORMAT, "variant": c.variant, "n_robots": c.robots, "trainer": "dagger",
                "student_config": self.student_config.to_dict(), "students": states, "shared": c.shared,
                "commit": False, "expert": c.expert}

    def load(self, state: dict) -> None:
        for s, sd in zip(self.students, state["students"]):
            s.load_state_dict(sd)

    def start(self) -> None:
        """Load ``init_students``'s weights where the config names them."""
        if self.config.init_students is not None:
            _start_from(self.students, self.config, self.student_config)


def make_networks(config: DaggerConfig) -> Networks:
    """The networks a run trains (``config.network``), on its device, with the run's initial weights."""
    if config.network == "teacher":
        from mjexplore.learning.teacher_dagger import TeacherNets

        return TeacherNets(config, config.torch_device())
    return StudentNets(config, config.torch_device())


@dataclass
class Progress:
    """What a checkpoint restores besides weights and optimiser."""

    iteration: int = 0
    """Iterations finished."""
    best_score: float = math.inf
    best_iteration: int = 0


@dataclass(frozen=True)
class DaggerResult:
    out_dir: Path
    checkpoint: Path
    best_checkpoint: Path
    iterations: int
    samples: int
    best_iteration: int
    best_completion_s: float
    expert_completion_s: float | None
    """None where the run does not score its expert (``validate_expert: false``)."""
    wall_time_s: float


def _check_resumable(config: DaggerConfig, saved: dict, path: Path) -> None:
    def flat(d: dict, prefix: str = "") -> dict:
        out = {}
        for k, v in d.items():
            out |= flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k: v}
        return out

    now, then = flat(config.to_dict()), flat(_with_defaults(saved))
    changed = sorted(k for k in now.keys() | then.keys()
                     if now.get(k) != then.get(k) and k.split(".")[0] not in _RESUMABLE_CHANGES)
    if changed:
        raise MjexploreError(f"{path}: config differs from the run's ({', '.join(changed)}); "
                             "resume with the same config")


def dagger(config: DaggerConfig, out_dir: str | Path, resume: bool = False,
           max_iterations_here: int | None = None) -> DaggerResult:
    """Run (or resume) a DAgger run in ``out_dir``; ``max_iterations_here`` stops early (tests: an interruption)."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    if not resume:
        refuse_nonempty_run_folder(out, CHECKPOINT, reusable=_RUN_FILES)
    (out / DATA).mkdir(parents=True, exist_ok=True)
    ckpt_path, best_path, log_path = out / CHECKPOINT, out / BEST, out / LOG
    nets = make_networks(config)
    state = None
    if resume:
        if not ckpt_path.exists():
            raise MjexploreError(f"{out}: nothing to resume (no {CHECKPOINT}); run without --resume to start")
        state = load_checkpoint(ckpt_path, nets.format)
        _check_resumable(config, state.get("dagger_config", {}), ckpt_path)
    rehearsed = _rehearsal_chunks(config)
    optimizer = torch.optim.Adam([p for m in nets.modules for p in m.parameters()], lr=config.lr)
    rng = np.random.default_rng(config.seed)
    progress = Progress()
    if state is None:
        nets.start()
    else:
        nets.load(state)
        optimizer.load_state_dict(state["optimizer"])
        rng.bit_generator.state = state["numpy_rng"]
        progress = Progress(int(state["iteration"]), float(state["best"]["score"]), int(state["best"]["iteration"]))
    trim_rows(log_path, lambda rows: [r for r in rows if int(r["iteration"]) <= progress.iteration])
    starts_from = _start_record(config, out, resume)
    atomic_write_json(out / "config.json", {"dagger_config": config.to_dict(), **_network_record(nets), **starts_from})
    with MissionRunner(config, config.workers, make_networks) as runner:
        expert_val = _expert_validation(config, out, runner)

        def save(path: Path, with_training_state: bool) -> None:
            body = nets.payload() | {"iteration": progress.iteration, "validation_maps": list(config.validation_maps),
                                     "best": {"score": progress.best_score, "iteration": progress.best_iteration}}
            if with_training_state:
                body |= {"dagger_config": config.to_dict(), "optimizer": optimizer.state_dict(),
                         "numpy_rng": rng.bit_generator.state}
            save_checkpoint(path, body)

        here = 0
        chunks = rehearsed
        first = len(chunks)  # this run's chunks follow the rehearsed ones
        while progress.iteration < config.iterations and (max_iterations_here is None or here < max_iterations_here):
            k = progress.iteration
            t_collect = time.perf_counter()
            meta = _chunk(config, out / DATA, k, nets, runner)
            while len(chunks) - first <= k:  # each chunk read once per call, not once per iteration
                chunks.append(load_chunk(out / DATA / f"iter_{len(chunks) - first:03d}.npz"))
            data = ImitationData.concat(chunks, config.robots)
            t_train = time.perf_counter()
            losses = [nets.train_epoch(data, optimizer, rng) for _ in range(config.epochs_per_iteration)]
            t_validate = time.perf_counter()
            ev = validate(nets, config, runner)
            t_end = time.perf_counter()
            progress.iteration += 1
            here += 1
            save(iteration_checkpoint(out, progress.iteration), with_training_state=False)
            if ev["completion_s"] <= progress.best_score:  # a tie keeps the later, longer-trained students
                progress.best_score, progress.best_iteration = ev["completion_s"], progress.iteration
                save(best_path, with_training_state=False)
            append_rows(log_path, [{
                "iteration": progress.iteration, "beta": round(meta["beta"], 4), "samples": len(data),
                "episodes": meta["episodes"], "collect_completion_s": round(float(np.mean(meta["completion_s"])), 1),
                "train_loss": round(losses[-1][0], 5), "train_accuracy": round(losses[-1][1], 4),
                "updates": sum(x[2] for x in losses), "val_completion_s": round(ev["completion_s"], 1),
                "val_completed": ev["completed"], "expert_val_completion_s": _round(expert_val["completion_s"]),
                "best_iteration": progress.best_iteration, "collect_s": round(t_train - t_collect, 1),
                "train_s": round(t_validate - t_train, 1), "validate_s": round(t_end - t_validate, 1),
                "wall_time_s": round(t_end - t0, 1)}], LOG_FIELDS)
            save(ckpt_path, with_training_state=True)
    if not ckpt_path.exists():
        save(ckpt_path, with_training_state=True)
    samples = sum(json.loads((out / DATA / f"iter_{j:03d}.json").read_text())["samples"]
                  for j in range(progress.iteration))
    result = DaggerResult(out, ckpt_path, best_path, progress.iteration, samples, progress.best_iteration,
                          progress.best_score, expert_val["completion_s"], round(time.perf_counter() - t0, 2))
    atomic_write_json(out / "summary.json", {k: str(v) if isinstance(v, Path) else v
                                             for k, v in dataclasses.asdict(result).items()})
    return result


def iteration_checkpoint(out: Path, iteration: int) -> Path:
    """The weights a run held after ``iteration`` (1-based), in the format of ``best.pt``."""
    return out / ITERATIONS / f"it_{iteration:03d}.pt"


def _network_record(nets: Networks) -> dict:
    """config.json's record of the networks' configs."""
    if isinstance(nets, StudentNets):
        return {"student_config": nets.student_config.to_dict()}
    return {"actor_config": nets.actor_config.to_dict()}


def _start_record(config: DaggerConfig, out: Path, resume: bool) -> dict:
    """config.json's record of the checkpoint the run started from, by path and SHA-256, taken when it started:
    shipping may overwrite that file later (a resumed run keeps the record it has)."""
    path = config.init_teacher or config.init_students
    if path is None:
        return {}
    if resume:  # a run started before the record was kept cannot know what the file held then: null
        stored = out / "config.json"
        kept = json.loads(stored.read_text()).get("starts_from") if stored.exists() else None
        return {"starts_from": kept or {"path": str(path), "sha256": None}}
    return {"starts_from": {"path": str(path), "sha256": sha256_file(path)}}


def _round(value: float | None) -> float | str:
    return "" if value is None else round(value, 1)


def _with_defaults(saved: dict) -> dict:
    """A stored config with `_ADDED_FIELDS` it lacks at their old behaviour's values, so that older runs resume and
    their chunks stay valid; a missing record stays empty (and differs from any config)."""
    added = {k: v for k, v in _ADDED_FIELDS.items() if k not in saved and k not in _RESUMABLE_CHANGES}
    return added | saved if saved else {}


def _start_from(students: list[Student], config: DaggerConfig, student_cfg: StudentConfig) -> None:
    """Load ``config.init_students``'s weights into ``students``; refuse a checkpoint of other networks."""
    path = Path(config.init_students)
    payload = load_checkpoint(path, STUDENT_FORMAT)
    try:
        theirs = (StudentConfig.from_dict(payload["student_config"]), payload["n_robots"], bool(payload.get("shared")))
    except (KeyError, TypeError, ValueError) as exc:
        raise MjexploreError(f"{path}: init_students is not a student checkpoint this version reads ({exc})") from None
    if theirs != (student_cfg, config.robots, config.shared):
        raise MjexploreError(f"{path}: init_students holds other students (variant, sizes, {theirs[1]} robots, "
                             f"shared {theirs[2]}) than this run's (variant {config.variant}, {config.robots} "
                             f"robots, shared {config.shared})")
    for s, sd in zip(students, payload["students"]):
        s.load_state_dict(sd)


def _chunk(config: DaggerConfig, data_dir: Path, iteration: int, nets: Networks, runner: MissionRunner) -> dict:
    """Iteration ``iteration``'s collected decisions on disk (collected now unless an interrupted call of the same
    run left them); returns its record (episodes, beta, completion times, samples)."""
    chunk_path = data_dir / f"iter_{iteration:03d}.npz"
    meta_path = chunk_path.with_suffix(".json")
    if chunk_path.exists() and meta_path.exists():
        meta = json.loads(meta_path.read_text())
        if _with_defaults(meta.get("config") or {}) != config.collection_key():
            raise MjexploreError(f"{meta_path}: collected with another config; use another --out folder")
        return meta
    decisions, times = collect(config, iteration, nets, runner)
    if not decisions:
        raise MjexploreError("an iteration collected no decisions (no robot ever had a frontier on the maps?)")
    save_chunk(chunk_path, chunk_arrays(decisions))
    meta = {"episodes": config.episodes_per_iteration, "beta": config.beta0 * config.beta_decay ** iteration,
            "completion_s": times, "samples": len(decisions), "labels": sum(d.weight > 0 for d in decisions),
            "config": config.collection_key()}
    atomic_write_json(meta_path, meta)
    return meta


def _rehearsal_chunks(config: DaggerConfig) -> list[dict[str, np.ndarray]]:
    """The chunks of ``config.rehearse``'s run, their episodes numbered below 0 (apart from this run's)."""
    if config.rehearse is None:
        return []
    run = Path(config.rehearse)
    try:
        robots = json.loads((run / "config.json").read_text())["dagger_config"]["robots"]
        paths = sorted((run / DATA).glob("iter_*.npz"))
    except (OSError, ValueError, KeyError) as exc:
        raise MjexploreError(f"{run}: rehearse names no DAgger run folder ({exc})") from None
    if robots != config.robots or not paths:
        raise MjexploreError(f"{run}: rehearse needs a DAgger run of {config.robots} robots with collected data "
                             f"(it has {robots} robots, {len(paths)} chunks)")
    chunks = [c | {"episode": -1 - c["episode"]} for c in map(load_chunk, paths)]
    if config.rehearse_share < 1:
        # A stream of its own (spawn_key): [seed, k] would be the seed of episode k (`episode_seed`).
        draws = np.random.default_rng(np.random.SeedSequence(config.seed, spawn_key=(REHEARSE_STREAM,)))
        for c in chunks:
            drop = draws.random(len(c["weight"])) >= config.rehearse_share
            for key in ("weight", "label", "soft_p"):  # no label, hard or soft, where the weight is 0
                if key in c:
                    c[key] = np.where(drop.reshape((-1,) + (1,) * (c[key].ndim - 1)), 0, c[key]).astype(c[key].dtype)
    return chunks


def labels_collected(out: Path, iterations: int) -> int:
    """Labelled decisions in a run's first ``iterations`` chunks (counted in the chunk where its record, written
    before ``label_fraction`` existed, does not say)."""
    total = 0
    for j in range(iterations):
        chunk = out / DATA / f"iter_{j:03d}.npz"
        meta = json.loads(chunk.with_suffix(".json").read_text())
        total += meta["labels"] if "labels" in meta else int((load_chunk(chunk)["weight"] > 0).sum())
    return total


def _expert_validation(config: DaggerConfig, out: Path, runner: MissionRunner) -> dict:
    """The expert's own score on the validation runs (computed once per run folder)."""
    path = out / "expert_validation.json"
    if path.exists():
        return json.loads(path.read_text())
    if not config.validate_expert:
        return {"completion_s": None, "completed": None}
    ev = validate(None, config, runner)
    atomic_write_json(path, ev)
    return ev
