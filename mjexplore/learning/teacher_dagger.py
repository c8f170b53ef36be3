"""DAgger for the centralised MR-SAC actor: the teacher imitates an expert on its own states, as the students do.

Why: cloning a classic planner's episodes (`mjexplore.learning.demos`) trains the actor on the expert's states
only, and the actor's own errors lead it where no label is. The students only came near their expert with DAgger
and the frontier feature layers (docs/imitation.md), so the teacher gets both: each head reads its robot's
layers, built from the robot's view on the team's observation (`ActorConfig.n_feature_layers`).

A team decision is stored as n per-robot `Decision` rows, robot 0 first, that share the team's observation;
each holds its robot's feature layers, action mask and the expert's pixel. Training rebuilds the joint samples
from them: the actor's LSTM steps once per team decision, as it did acting. The expert labels the robots one
after another, each hearing the goals the expert gave the robots before it (as `Exploration.decide` runs a
per-robot planner). The actor acts in turn as well (``in_turn``): robot i chooses among the frontiers robots
0..i-1 left, its feature layers counting their new goals as claims; it trains on the masks and layers the
expert's earlier labels give (teacher forcing). Heads that choose at once pick the same best frontier, and the
team's rule then sends the later robots to the frontiers nearest it.
"""

from __future__ import annotations

import numpy as np
import torch

from mjexplore.decision.candidates import LocalCandidates
from mjexplore.decision.selectors.base import Goal, GoalSelector, RobotView
from mjexplore.errors import MjexploreError
from mjexplore.learning.distill import Window, plan_windows, select_hidden, store_hidden
from mjexplore.learning.imitation_data import LABEL_STREAM, N_FEATURES, Decision, ImitationData
from mjexplore.policies.checkpoint import FORMAT, load_actor
from mjexplore.policies.expert import goal_pixels
from mjexplore.policies.networks import Actor, claimed_in_turn
from mjexplore.policies.planners import MrSacPlanner, hearing, pixel_goal


class TeacherDaggerSelector(GoalSelector):
    """Executes the expert's goals with probability ``beta``, else the teacher's; records every team decision
    (the teacher's recurrent state steps at each), each robot labelled with the expert's pixel."""

    name = "dagger-teacher"
    joint = True
    uses_info_gain = True

    def __init__(self, expert: GoalSelector, teacher: MrSacPlanner, beta: float, rng: np.random.Generator,
                 episode: int, label_fraction: float = 1.0, seed: int = 0):
        self.expert, self.teacher, self.beta, self.mix, self.episode = expert, teacher, beta, rng, episode
        self.label_fraction = label_fraction
        self.label_draws = np.random.default_rng([seed, LABEL_STREAM])  # apart from the mixing draws
        self.privileged = expert.privileged  # the expert may see the true map; the teacher never does
        self.claim_radius_m = teacher.claim_radius_m = expert.claim_radius_m
        self.decisions: list[Decision] = []
        self._step = 0

    def reset(self, n_robots: int, rng: np.random.Generator) -> None:
        super().reset(n_robots, rng)
        self.expert.reset(n_robots, rng)
        self.teacher.reset(n_robots, rng)
        self._step = 0

    def bind_truth(self, free: np.ndarray) -> None:
        self.expert.bind_truth(free)

    def bind_exploration(self, exp) -> None:
        self.expert.bind_exploration(exp)

    def choose(self, view: RobotView) -> Goal | None:  # pragma: no cover - joint selector
        raise RuntimeError("the teacher decides for the team: use choose_team")

    def choose_team(self, views: list[RobotView]) -> list[Goal | None]:
        cand, mask = self.teacher.team_candidates(views)
        mine = self.teacher.goals_from(views, cand, mask)
        expert_drives = self.mix.random() < self.beta
        labelled = expert_drives or self.label_fraction >= 1 or self.label_draws.random() < self.label_fraction
        theirs = self.expert_goals(views) if labelled else None
        labels = goal_pixels(theirs, cand, mask) if labelled else np.full(len(views), -1)
        for i in range(len(views)):
            own = int(cand.robot_pixel[i])
            label = int(labels[i]) if labels[i] >= 0 else (own if labelled and theirs[i] is None and mask[i, own]
                                                           else None)
            # Robot i's layers as acting builds them had robots 0..i-1 taken the expert's pixels (teacher forcing).
            before = [] if theirs is None else [None if a < 0 else pixel_goal(cand, a) for a in labels[:i]]
            local = LocalCandidates(cand.obs, cand.frontier_xy, mask[i], cand.pixel_to_frontier, own,
                                    self.teacher.features_for(views, cand, i, before))
            self.decisions.append(Decision.of(local, label, i, self.episode, self._step))
        self._step += 1
        return theirs if expert_drives else mine

    def expert_goals(self, views: list[RobotView]) -> list[Goal | None]:
        """The expert's goals robot by robot, each robot hearing the goals given before it (an expert that
        simulates the mission ahead starts its copies from them: `GoalSelector.choose_after`)."""
        goals: list[Goal | None] = []
        for view in views:
            heard = hearing(view, [None if g is None else g.xy for g in goals], self.expert.claim_radius_m)
            goals.append(self.expert.choose_after(heard, goals))
        return goals


def check_team_rows(data: ImitationData, n_robots: int) -> None:
    """Check that the data holds whole team decisions: robot i's row ``i`` after robot 0's, at its step."""
    a = data.arrays
    first = np.flatnonzero(a["robot"] == 0)
    if len(data) != len(first) * n_robots:
        raise MjexploreError(f"{len(data)} rows are not whole decisions of {n_robots} robots (teacher data)")
    for i in range(1, n_robots):
        rows = first + i
        grouped = not rows.size or rows[-1] < len(data) and bool(
            (a["robot"][rows] == i).all() and (a["episode"][rows] == a["episode"][first]).all()
            and (a["step"][rows] == a["step"][first]).all())
        if not grouped:
            raise MjexploreError("teacher data whose rows are not grouped by team decision")


def team_window_loss(actor: Actor, data: ImitationData, window: Window, hidden
                     ) -> tuple[torch.Tensor, int, int, tuple]:
    """Mean NLL of every robot's label over a window of team decisions (``window.index``: robot 0's rows);
    returns (loss, correct, count, state of all lanes). Unlabelled robots carry no loss."""
    n = actor.config.n_robots
    rows, t = window.index.shape
    base = window.index.reshape(-1)
    every = (base[:, None] + np.arange(n)).reshape(-1)
    dev = actor.lstm.weight_hh_l0.device
    layers = data.layers(base)
    obs = torch.from_numpy(layers).to(dev).float().view(rows, t, *layers.shape[1:])
    feats = torch.from_numpy(data.features(every)).to(dev).view(rows, t, n, N_FEATURES, data.size, data.size)
    scale = torch.from_numpy(data.arrays["scale"][base].astype(np.float32)).to(dev).view(rows, t, 1)
    mask = torch.from_numpy(data.masks(every)).to(dev).view(rows, t, n, -1)
    label = torch.from_numpy(data.arrays["label"][every]).to(dev).view(rows, t, n)
    weight = torch.from_numpy(data.arrays["weight"][every] > 0).to(dev).view(rows, t, n)
    mask = claimed_in_turn(mask, label, weight)  # the masks the actor chooses from, acting in turn
    counted = weight & torch.from_numpy(window.valid).to(dev)[..., None]
    lanes = torch.from_numpy(window.lanes).to(dev)
    if hidden is None:
        hidden = actor.initial_hidden(int(window.lanes.max()) + 1)
    h0 = select_hidden(hidden, lanes, torch.from_numpy(window.reset).to(dev))
    _, log_probs, _, h1 = actor(obs, scale, mask, h0, feats)
    nll = -log_probs.gather(-1, label[..., None]).squeeze(-1)
    count = int(counted.sum())
    loss = torch.where(counted, nll, torch.zeros((), device=dev)).sum() / max(count, 1)
    correct = int(((log_probs.argmax(-1) == label) & counted).sum())
    return loss, correct, count, store_hidden(hidden, lanes, h1)


class TeacherNets:
    """The teacher as DAgger trains it (`mjexplore.learning.dagger.dagger`'s networks): one actor."""

    format = FORMAT

    def __init__(self, config, device: torch.device):
        """``config``: the run's `mjexplore.learning.dagger.DaggerConfig` (``network: teacher``; not imported: that
        module builds this class)."""
        self.config = config
        self.actor_config = config.teacher.actor_config(config.robots)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(config.seed)
            self.actor = Actor(self.actor_config).to(device)
        self.actor.eval()
        self.modules = [self.actor]

    def start(self) -> None:
        """Load ``init_teacher``'s weights where the config names them (its actor config must be this run's)."""
        if self.config.init_teacher is not None:
            try:
                actor = load_actor(self.config.init_teacher, self.config.robots, self.actor_config)
            except MjexploreError as exc:
                raise MjexploreError(f"init_teacher: {exc} (start from a run of the same teacher: config)") from None
            self.actor.load_state_dict(actor.state_dict())

    def acting(self) -> MrSacPlanner:
        return MrSacPlanner(actor=self.actor, commit=False, in_turn=True)

    def collector(self, expert: GoalSelector, beta: float, rng: np.random.Generator, episode: int,
                  seed: int) -> TeacherDaggerSelector:
        return TeacherDaggerSelector(expert, self.acting(), beta, rng, episode, self.config.label_fraction, seed)

    def train_epoch(self, data: ImitationData, optimizer, rng: np.random.Generator) -> tuple[float, float, int]:
        """One pass over every team decision sequence; returns (mean loss, accuracy, updates)."""
        check_team_rows(data, self.config.robots)
        plan = plan_windows(data.sequences([0]), self.config.batch_size, self.config.seq_len, rng)
        hidden, loss_sum, correct, count = None, 0.0, 0, 0
        self.actor.train()
        for window in plan:
            optimizer.zero_grad(set_to_none=True)
            loss, c, k, hidden = team_window_loss(self.actor, data, window, hidden)
            loss.backward()
            optimizer.step()
            loss_sum += loss.detach().item() * k
            correct += c
            count += k
        self.actor.eval()
        return loss_sum / max(count, 1), correct / max(count, 1), len(plan)

    def payload(self) -> dict:
        """What loads as an MR-SAC actor (`mjexplore.policies.checkpoint.load_actor`, ``--planner mrsac=PATH``)."""
        return {"format": FORMAT, "n_robots": self.config.robots, "trainer": "dagger",
                "actor_config": self.actor_config.to_dict(),
                "actor": {k: v.detach().cpu().clone() for k, v in self.actor.state_dict().items()},
                "commit": False, "in_turn": True, "expert": self.config.expert}

    def load(self, state: dict) -> None:
        self.actor.load_state_dict(state["actor"])
