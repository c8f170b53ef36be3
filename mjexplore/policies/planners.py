"""Learned planners behind the selector protocol: the MR-SAC teacher (``mrsac``) and the students (``student``).

``mrsac`` decides for the whole team at once from the team view (the robots' maps merged: it is meant to
run with full communication, as it was trained). ``student``: every robot runs its own student network
on its own local observation (its map, its frontiers, teammates where it last heard of them) with its
own recurrent state. Re-decision rule (the runner's, shared by every planner): all robots re-decide when
any robot reaches its goal or its goal becomes unreachable, hopeless or explored, and idle robots every
few seconds; a robot hears a teammate's new goal when they are linked.

Goal commitment (``commit=True``, the default; a deviation from the paper, where every robot re-decides):
a robot keeps its goal while that goal is still a frontier it may go to, and the network chooses for the
others. Measured: without it a deterministic actor re-deciding every 5 s (an idle robot's trigger) can swap
two robots' goals back and forth and never arrive; classic selectors are stable by construction.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from mjexplore.errors import MjexploreError
from mjexplore.decision.observation import OBS_SIZE
from mjexplore.paths import CHECKPOINT_DIR
from mjexplore.planning.reach import nearest_index, within_radius
from mjexplore.decision.selectors.base import Goal, GoalSelector, RobotView
from mjexplore.decision.selectors.nearest import NearestFrontier


DEFAULT_STUDENT_VARIANT = 1
"""The shipped students ``student`` loads: Table 1's variant 1 with the frontier feature layers, trained by DAgger,
which beat variant 6 for 3, 4 and 5 robots on the unseen maps (docs/imitation.md)."""


def default_checkpoint(kind: str, n_robots: int, variant: int = DEFAULT_STUDENT_VARIANT) -> Path:
    name = f"student-v{variant}-{n_robots}robots.pt" if kind == "student" else f"{kind}-{n_robots}robots.pt"
    path = CHECKPOINT_DIR / name
    if not path.exists():
        raise MjexploreError(f"no shipped {kind} checkpoint for {n_robots} robots ({path}); "
                             f"train one and pass --checkpoint PATH")
    return path


def checkpoint_for(path: str | Path | None, kind: str, n_robots: int, variant: int = DEFAULT_STUDENT_VARIANT) -> Path:
    """The checkpoint a learned planner loads for a team of ``n_robots``: the shipped one when ``path`` is None;
    ``{n}`` in ``path`` stands for the team size (``student=runs/s1-{n}robots/best.pt`` in a sweep over sizes)."""
    if path is None:
        return default_checkpoint(kind, n_robots, variant)
    return Path(str(path).replace("{n}", str(n_robots)))


COMMIT_RADIUS_M = 1.0
"""A kept goal must still have a frontier centre (of the robot's own view) this close."""


def _still_frontier(view: RobotView, goal_xy) -> bool:
    """Whether ``goal_xy`` is still near a frontier the robot may go to (blacklisted ones are not in its view)."""
    if not view.frontiers:
        return False
    centres = np.array([f.centre_xy for f in view.frontiers], dtype=np.float64)
    return bool(within_radius(np.asarray(goal_xy)[None], centres, COMMIT_RADIUS_M)[0])


def _tensor(obs, features: np.ndarray | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """(1, C, S, S) float input (the feature layers after the observation's, when given) and (1, 1) scale."""
    layers = torch.from_numpy(obs.layers).float()
    if features is not None:
        layers = torch.cat([layers, torch.from_numpy(features)])
    return layers[None], torch.tensor([[obs.scale_m_per_px]], dtype=torch.float32)


class MrSacPlanner(GoalSelector):
    """The MR-SAC actor choosing every robot's frontier from the merged team view.

    An actor with frontier feature layers (``n_feature_layers > 0``, trained by
    `mjexplore.learning.teacher_dagger`) gets each robot's layers, built from its own view on the team's
    observation. ``commit=None`` takes the checkpoint's rule (``"commit"`` in it; True for checkpoints without
    one, and for a given ``actor``). ``in_turn=None`` likewise (``"in_turn"``; False without): the robots choose
    in index order, each among the frontiers the robots before it left (`Actor.act_in_turn`).

    ``share``: a robot the team's rule leaves standing (fewer frontiers than robots: paper 3.3.3, the training
    env's rule; or none left that it has not given up on) heads instead for the nearest frontier by path of its
    own view, shared with a teammate, as the classic planners share when every frontier is claimed. A shared goal
    is not kept by goal commitment: the robot the network sent there keeps it. Standing robots cost the teams
    most of their time on rooms and mazes (docs/imitation.md, "Robots that stand"); ``share=False`` keeps the
    paper's rule.
    """

    name = "mrsac"
    joint = True
    rules_revision = 2  # 1: no robot is sent to a frontier it gave up on; 2: robots left without one share

    def __init__(self, checkpoint: str | Path | None = None, n_robots: int | None = None, deterministic: bool = True,
                 commit: bool | None = None, actor=None, in_turn: bool | None = None, share: bool = True):
        """The candidates are made from the team's merged map by the mission's rules (`RobotView.rules`), as the
        training env makes them. ``actor``: a network to act with instead of a checkpoint's (training uses it)."""
        self._path = checkpoint
        self._n = n_robots
        self.share = share
        self.deterministic = deterministic
        self._commit_arg, self._in_turn_arg = commit, in_turn
        self.commit = True if commit is None else commit
        self.in_turn = bool(in_turn)
        self.actor = actor
        self._given = actor is not None
        self._set_features()

    def _set_features(self) -> None:
        self.features = self.actor is not None and self.actor.config.n_feature_layers > 0
        self.uses_info_gain = self.features  # the gain layer needs the frontiers' information gains

    def reset(self, n_robots: int, rng: np.random.Generator) -> None:
        from mjexplore.policies.checkpoint import load_actor, load_checkpoint

        super().reset(n_robots, rng)
        if self._given and self.actor.config.n_robots != n_robots:
            raise MjexploreError(f"an actor for {self.actor.config.n_robots} robots in a team of {n_robots}")
        if self.actor is None or self.actor.config.n_robots != n_robots:
            path = checkpoint_for(self._path, "mrsac", n_robots)
            self.actor = load_actor(path, n_robots=n_robots)
            if self._commit_arg is None or self._in_turn_arg is None:
                payload = load_checkpoint(path)
                self.commit = bool(payload.get("commit", True)) if self._commit_arg is None else self._commit_arg
                self.in_turn = bool(payload.get("in_turn", False)) if self._in_turn_arg is None else self._in_turn_arg
            self._set_features()
        self.hidden = None
        self.generator = torch.Generator().manual_seed(int(rng.integers(2**31)))
        self._goals: list[tuple[float, float] | None] = [None] * n_robots

    def choose(self, view: RobotView) -> Goal | None:  # pragma: no cover - joint selector
        raise RuntimeError("mrsac decides for the team: use choose_team")

    def choose_team(self, views: Sequence[RobotView]) -> list[Goal | None]:
        cand, mask = self.team_candidates(views)
        return self.goals_from(views, cand, mask)

    def team_candidates(self, views: Sequence[RobotView]):
        """The team's candidates on the robots' merged maps and the action mask after goal commitment."""
        from mjexplore.decision.candidates import candidates_from_classes, without_given_up

        classes = np.maximum.reduce([v.classes for v in views])  # occupied > free > unknown
        robot_xy = np.array([v.pose[:2] for v in views])
        rules = views[0].rules
        if rules is None:
            raise RuntimeError("mrsac makes its candidates by the mission's rules: views made by a mission carry them")
        cand = candidates_from_classes(classes, views[0].frame, robot_xy, rules.costmap, rules.snap_radius_m,
                                       rules.frontier_min_size_cells, views[0].max_range_m, OBS_SIZE)
        # As the training env does: no robot is sent to a frontier it gave up on (it would give it up again, idle).
        cand = without_given_up(cand, [v.given_up_xy for v in views], rules.blacklist_radius_m)
        mask = cand.mask.copy()
        if self.commit:
            pixels = np.array(list(cand.pixel_to_frontier), dtype=np.int64)
            kept: dict[int, int] = {}
            for i, g in enumerate(self._goals):
                if g is None or not pixels.size or not _still_frontier(views[i], g):
                    continue
                xy = cand.frontier_xy[[cand.pixel_to_frontier[p] for p in pixels]]
                k = nearest_index(xy, g)
                if (np.linalg.norm(xy[k] - g) <= COMMIT_RADIUS_M and int(pixels[k]) not in kept.values()
                        and mask[i, pixels[k]]):  # never a frontier this robot gave up on
                    kept[i] = int(pixels[k])
            for i in range(len(views)):
                if i in kept:
                    mask[i] = False
                    mask[i, kept[i]] = True
                else:
                    mask[i, list(kept.values())] = False
                    if not mask[i].any():
                        mask[i, cand.robot_pixel[i]] = True
        return cand, mask

    def features_for(self, views: Sequence[RobotView], cand, i: int, goals_before: Sequence) -> np.ndarray:
        """Robot i's (5, S, S) feature layers on the team's observation, once it has heard ``goals_before``
        (robots 0..i-1's new goals as (x, y), None for none; empty: the goals known before the decision)."""
        from mjexplore.decision.features import feature_layers_on

        return feature_layers_on(hearing(views[i], goals_before, self.claim_radius_m), cand.obs, self.claim_radius_m)

    def goals_from(self, views: Sequence[RobotView], cand, mask: np.ndarray) -> list[Goal | None]:
        """The actor's goals on the team's candidates (its recurrent state steps once). Acting ``in_turn``, robot
        i's feature layers count the goals robots 0..i-1 just chose as theirs."""
        from mjexplore.decision.candidates import assign_goals

        obs, scale = _tensor(cand.obs)
        mask_t = torch.from_numpy(mask)[None]
        if self.in_turn:
            def features_of(i: int, earlier: list[int]):
                before = [pixel_goal(cand, a) for a in earlier]
                return torch.from_numpy(self.features_for(views, cand, i, before))[None]

            actions, self.hidden = self.actor.act_in_turn(obs, scale, mask_t, self.hidden, self.deterministic,
                                                          self.generator, features_of if self.features else None)
        else:
            feats = None
            if self.features:
                feats = torch.from_numpy(np.stack([self.features_for(views, cand, i, []) for i in range(len(views))]))
                feats = feats[None]
            actions, self.hidden = self.actor.act(obs, scale, mask_t, self.hidden, deterministic=self.deterministic,
                                                  generator=self.generator, features=feats)
        goals, _ = assign_goals(actions[0].numpy(), dataclasses.replace(cand, mask=mask), OBS_SIZE)  # the env's rule
        self._goals = [None if g is None else g.xy for g in goals]  # a shared goal is not the robot's to keep
        if self.share:
            goals = [shared_goal(views[i]) if g is None else g for i, g in enumerate(goals)]
        return [None if g is None else Goal(g.xy, None) for g in goals]


def shared_goal(view: RobotView) -> Goal | None:
    """The nearest frontier by path of the robot's own view, teammates' goals or not (nearest frontier's choice
    with the claims cleared, as the runner clears them); None without one."""
    return NearestFrontier().choose(dataclasses.replace(view, teammate_goal_xy=np.full_like(view.teammate_goal_xy,
                                                                                             np.nan)))


def pixel_goal(cand, pixel: int) -> tuple[float, float] | None:
    """The frontier centre a chosen pixel stands for (None: the robot stays)."""
    k = cand.pixel_to_frontier.get(int(pixel))
    return None if k is None else tuple(map(float, cand.frontier_xy[k]))


def hearing(view: RobotView, goals_before: Sequence, claim_radius_m: float) -> RobotView:
    """``view`` once its robot has heard the goals just given to robots 0.. (``goals_before[j]``: robot j's goal
    (x, y), or None for none), with the runner's rule that a robot finding every frontier it can reach claimed is
    shown no claims (`mjexplore.mission.runner.all_reachable_claimed`). Close to, not exactly, the view the
    runner builds after telling everyone: where that rule already cleared the view's claims before the decision,
    the later robots' old goals stay cleared."""
    from mjexplore.mission.runner import all_reachable_claimed

    if not len(goals_before):
        return view
    heard = view.teammate_goal_xy.copy()
    for j, g in enumerate(goals_before):
        heard[j] = np.nan if g is None else g
    view = dataclasses.replace(view, teammate_goal_xy=heard)
    if all_reachable_claimed(view, claim_radius_m):
        view = dataclasses.replace(view, teammate_goal_xy=np.full_like(heard, np.nan))
    return view


class StudentPlanner(GoalSelector):
    """Each robot's own student network on its own local observation, with its own recurrent state.

    Students with frontier feature layers (``n_feature_layers > 0``, trained by `mjexplore.learning.dagger`)
    get them built from each robot's view. ``commit=None`` takes the checkpoint's rule (``"commit"`` in it;
    True for checkpoints without one); imitation-trained students were trained without goal commitment.
    """

    name = "student"

    def __init__(self, checkpoint: str | Path | None = None, variant: int = DEFAULT_STUDENT_VARIANT,
                 deterministic: bool = True,
                 commit: bool | None = None, students: Sequence | None = None):
        """``students``: networks to act with (one per robot) instead of a checkpoint's (training uses it)."""
        self._path = checkpoint
        self.variant = variant
        self.deterministic = deterministic
        self._commit_arg = commit
        self.commit = True if commit is None else commit
        self.students: list = list(students) if students is not None else []
        self._given = students is not None
        self._n: int | None = len(self.students) if students is not None else None
        self._set_features()

    def _set_features(self) -> None:
        self.features = bool(self.students) and self.students[0].config.n_feature_layers > 0
        self.uses_info_gain = self.features  # the gain layer needs the frontiers' information gains

    def reset(self, n_robots: int, rng: np.random.Generator) -> None:
        from mjexplore.policies.checkpoint import STUDENT_FORMAT, load_checkpoint, students_from_payload

        super().reset(n_robots, rng)
        if self._given and self._n != n_robots:
            raise MjexploreError(f"{self._n} students for a team of {n_robots} robots")
        if not self.students or self._n != n_robots:
            path = checkpoint_for(self._path, "student", n_robots, self.variant)
            payload = load_checkpoint(path, STUDENT_FORMAT)
            self.students = students_from_payload(payload, path, n_robots)  # one network per robot (paper 3.4)
            if self._commit_arg is None:
                self.commit = bool(payload.get("commit", True))
            self._n = n_robots
            self._set_features()
        self.hidden: list = [None] * n_robots
        self.generator = torch.Generator().manual_seed(int(rng.integers(2**31)))
        self._goals: list[tuple[float, float] | None] = [None] * n_robots

    def candidates(self, view: RobotView):
        """Robot ``view.index``'s local candidates, with feature layers when its student takes them."""
        from mjexplore.decision.candidates import candidates_from_view

        return candidates_from_view(view, OBS_SIZE, features=self.features, claim_radius_m=self.claim_radius_m)

    def choose(self, view: RobotView) -> Goal | None:
        return self.goal_from(view, self.candidates(view))

    def goal_from(self, view: RobotView, cand) -> Goal | None:
        """The student's goal on candidates ``cand`` of ``view`` (its recurrent state steps once)."""
        if not cand.pixel_to_frontier:
            return None
        obs, scale = _tensor(cand.obs, cand.features)
        mask = torch.from_numpy(cand.mask)[None]
        student, before = self.students[view.index], self.hidden[view.index]
        action, self.hidden[view.index] = student.act(obs, scale, mask, before, deterministic=self.deterministic,
                                                      generator=self.generator)
        prev = self._goals[view.index]
        if self.commit and prev is not None and _still_frontier(view, prev) \
                and not self._claimed_by_teammate(view, np.asarray(prev)):
            return Goal(prev, None)  # its goal is still there and still its own: keep it (the RNN has seen the step)
        k = cand.pixel_to_frontier.get(int(action.reshape(-1)[0]))
        if k is None and self._unclaimed(view, cand.frontier_xy):
            # Staying is for robots with no frontier to go to (the team env's rule, applied with what this robot
            # knows): with a frontier no teammate is heading for, take the student's best frontier instead.
            mask = mask.clone()
            mask[0, cand.own_pixel] = bool(cand.own_pixel in cand.pixel_to_frontier)
            action, _ = student.act(obs, scale, mask, before, deterministic=self.deterministic,
                                    generator=self.generator)
            k = cand.pixel_to_frontier.get(int(action.reshape(-1)[0]))
        goal = None if k is None else Goal(tuple(map(float, cand.frontier_xy[k])), k)
        self._goals[view.index] = None if goal is None else goal.xy
        return goal

    @staticmethod
    def _claimed_by_teammate(view: RobotView, xy: np.ndarray, radius_m: float = COMMIT_RADIUS_M) -> bool:
        goals = view.teammate_goal_xy[np.isfinite(view.teammate_goal_xy).all(axis=1)]
        return bool(within_radius(np.asarray(xy)[None], goals, radius_m)[0])

    @staticmethod
    def _unclaimed(view: RobotView, frontier_xy: np.ndarray, radius_m: float = 1.0) -> bool:
        """Whether some frontier has no known teammate goal within ``radius_m``."""
        goals = view.teammate_goal_xy[np.isfinite(view.teammate_goal_xy).all(axis=1)]
        return bool((~within_radius(frontier_xy, goals, radius_m)).any())
