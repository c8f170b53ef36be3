"""`TeamExploreEnv`: the team as one agent (MR-SAC's view), a thin gymnasium adapter over `Exploration`.

One env step is one decision: every robot gets a goal (a pixel of the observation that is a frontier
centre), then the world runs, with physics, until the next decision or the end. Travel distance and
time therefore come from the simulation itself.

Reward per step, ``reward="paper"`` (paper 3.3.3, the default)::

    r = s_cell * |U_t ∩ ∪ E_i|  -  0.3 * s_cell * sum_{i<j} |E_i ∩ E_j|  -  sum_i d_i  -  Δt  -  5

U_t: cells unknown to the team at the decision, E_i: cells robot i scanned during the step, d_i its
distance driven, Δt the step's duration; each term is in ``info["reward_terms"]``. Its overlap term counts
every cell two robots scanned, known or not, and dominates the return (robots that start together cannot
avoid it), so the return does not order planners as their completion times do. ``reward="completion"``::

    r = -Δt  +  B * |F_t| / |A|  -  w * B * sum_{i<j} |E_i ∩ E_j ∩ F_t| / |A|

F_t: the cells of U_t ∩ ∪ E_i that the team's map holds free after the step, A: the free area reachable from
the start, B = ``explore_bonus_s``, w = ``new_overlap_weight``. Over an episode the bonus telescopes to B times
the coverage gained (the same for every completed episode), so the return is minus the completion time,
less the overlap on newly seen cells. A mission that ends short of the coverage goal (out of frontiers it can
reach, or at the time limit) is charged the time limit: its "time" terms add up to minus the limit, and it
ranks by the coverage it reached. ``python benchmarks/reward_order.py`` measures how each reward's return
orders planners against their completion times.

Actions: ``MultiDiscrete([S*S] * n)``, row-major pixels. ``info["action_mask"]`` (also `action_mask()`):
(n, S*S) int8, 1 where allowed (Gymnasium's mask dtype), allows the frontier centres' pixels (and, when
there are fewer frontiers than robots, each robot's own pixel: stay). `MultiDiscrete.sample` takes a
tuple of one (S*S,) int8 row per robot, which `sample_mask` makes::

    action = env.action_space.sample(mask=sample_mask(info["action_mask"]))

An int8 mask is not a boolean index: convert it (``mask != 0``) before indexing with it or negating it.
Inside, masks stay bool (`Candidates.mask`) and are converted where they are handed out.

Two robots choosing the same frontier: the first keeps it, the later one is sent to the nearest frontier
no one took (or stays); ``info["executed_action"]`` holds what was executed. Any action of the action space
is accepted, as Gymnasium's contract (and its env checker, which steps unmasked random actions) asks: an
action off the mask snaps to the nearest pixel the robot's mask allows (``invalid_action="nearest"``, the
default; ``executed_action`` tells). ``invalid_action="raise"`` raises `InvalidActionError` instead, for
code whose actions should never leave the mask (training), so that a masking bug is loud.

A mission can end in ``reset`` (on a tiny map the first scans may meet the coverage goal); Gymnasium's reset
cannot say so, so the first step then only reports the end: terminated, zero reward, every robot staying.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import ClassVar
from dataclasses import InitVar, dataclass, field

import gymnasium as gym
import numpy as np

from mjexplore.decision.candidates import (
    Candidates,
    InvalidActionError,
    allowed_action,
    assign_goals,
    candidates_from_classes,
    without_given_up,
)
from mjexplore.decision.observation import OBS_SIZE
from mjexplore.decision.selectors.base import Goal, GoalSelector, RobotView
from mjexplore.mission.comm import CommConfig
from mjexplore.mission.runner import Exploration, ExploreConfig, pair_overlaps
from mjexplore.sim import check_backend

REWARDS = ("paper", "completion")
MAX_SCALE_M_PER_PX = 1000.0
"""Metres per pixel at most: a 100 km map on 100 pixels."""


TEAM_EXPLORE = ExploreConfig(time_limit_s=900.0, comm=CommConfig(full=True))
"""`EnvConfig.explore`'s default: 900 s episodes, and the team's maps shared (the teacher decides for the team,
the centralized case); everything else as `ExploreConfig`'s defaults."""


@dataclass(frozen=True)
class EnvConfig:
    """Options of the team environment: its maps and team, the missions it runs (``explore``), the decision cap,
    the observation size and the reward."""

    maps: tuple[str, ...] = ("tiny/four_rooms",)
    """Map specs (bundled names, files, maze:SEED, rooms:SEED, hall:SEED); episodes cycle through them."""
    map_order: str = "cycle"
    """"cycle" through ``maps`` in order, or "random"."""
    robots: int = 3
    explore: ExploreConfig = field(default_factory=lambda: TEAM_EXPLORE)
    """The missions: the backend and its options, comm, the time limit, LiDAR noise (``explore.sim.lidar_noise``),
    navigation and mapping (YAML: a mapping of the fields to change)."""
    max_decisions: int = 400
    """Episodes are truncated after this many decisions."""
    obs_size: int = OBS_SIZE
    reward: str = "paper"
    """"paper" (paper 3.3.3) or "completion" (the return is minus the completion time; see the module)."""
    overlap_weight: float = 0.3
    decision_penalty: float = 5.0
    """"paper" reward only."""
    explore_bonus_s: float = 300.0
    """"completion" reward only: the return for exploring the whole reachable free area, in seconds."""
    new_overlap_weight: float = 0.05
    """"completion" reward only: the weight of newly seen free area that two robots both scanned; kept small, as a
    larger one reorders planners whose completion times differ (benchmarks/reward_order.py)."""
    invalid_action: str = "nearest"
    """What an action off the mask does: "nearest" snaps it to the nearest allowed pixel (any action of the
    space is valid, as Gymnasium expects); "raise" raises `InvalidActionError` (catches masking bugs)."""
    MOVED: ClassVar[dict[str, str]] = {
        **{k: f"explore.{k}" for k in ("backend", "kinematic", "event", "time_limit_s")},
        "comm_success": "explore.comm.success_prob", "full_comm": "explore.comm.full",
        "lidar_noise": "explore.sim.lidar_noise"}
    """Fields of older versions (stored configs hold them) and the nested field each became."""
    backend: InitVar[str | None] = None
    """Shorthand for ``explore.backend`` ("physics", the reference; "kinematic" or "event", fast, for training):
    ``EnvConfig(backend="event")``. Write-only: ``config.backend`` reads None on every instance; read
    ``config.explore.backend``."""

    def __post_init__(self, backend: str | None) -> None:
        if not self.maps:
            raise ValueError("EnvConfig.maps needs at least one map")
        if self.map_order not in ("cycle", "random") or self.invalid_action not in ("raise", "nearest"):
            raise ValueError(f"invalid EnvConfig {self}")
        if not isinstance(self.explore, ExploreConfig):
            raise ValueError(f"EnvConfig.explore must be an ExploreConfig, got {self.explore!r}")
        if backend is not None:
            check_backend("EnvConfig.backend", backend)
            object.__setattr__(self, "explore", dataclasses.replace(self.explore, backend=backend))
        from mjexplore.validation import require_int, require_nonnegative

        require_int(self, "robots", "max_decisions", minimum=1)
        require_int(self, "obs_size", minimum=8)
        require_nonnegative(self, "overlap_weight", "decision_penalty", "explore_bonus_s", "new_overlap_weight")
        if self.reward not in REWARDS:
            raise ValueError(f"EnvConfig.reward must be one of {REWARDS}, got {self.reward!r}")


def handed_out_mask(mask: np.ndarray) -> np.ndarray:
    """A bool mask as the envs hand it out: a fresh int8 array of 0/1 (Gymnasium's mask dtype)."""
    return np.asarray(mask, dtype=bool).astype(np.int8)


def sample_mask(action_mask: np.ndarray) -> tuple[np.ndarray, ...]:
    """``info["action_mask"]`` ((n, S*S), 0/1) as `MultiDiscrete.sample` takes it: a tuple of n (S*S,) int8 rows.

    ``env.action_space.sample(mask=sample_mask(info["action_mask"]))`` draws an allowed pixel for each robot.
    """
    rows = np.asarray(action_mask)
    if rows.ndim != 2:
        raise InvalidActionError(f"expected an (n, S*S) action mask, got shape {rows.shape}")
    return tuple(handed_out_mask(row != 0) for row in rows)


class _ExternalGoals(GoalSelector):
    """Placeholder selector: the agent chooses goals through `apply_goals`."""

    name = "external"

    def choose(self, view: RobotView) -> Goal | None:  # pragma: no cover - never called
        raise RuntimeError("goals come from env.step")


class TeamExploreEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, config: EnvConfig | None = None, render_mode: str | None = None, **overrides):
        super().__init__()
        if config is None:
            config = EnvConfig(**overrides)
        elif overrides:
            raise TypeError("pass either an EnvConfig or keyword overrides, not both")
        self.config = config
        self.render_mode = render_mode
        n, s = config.robots, config.obs_size
        self.observation_space = gym.spaces.Dict({
            "map": gym.spaces.Box(0, 1, shape=(4 + n, s, s), dtype=np.uint8),
            "scale": gym.spaces.Box(0.0, MAX_SCALE_M_PER_PX, shape=(1,), dtype=np.float32),
        })
        self.action_space = gym.spaces.MultiDiscrete(np.full(n, s * s, dtype=np.int64))
        self.exp: Exploration | None = None
        self._episode = 0
        self._cand: Candidates | None = None
        self._end_reported = False
        """Whether a step has returned the episode's end (stepping on is then an error)."""

    # ------------------------------------------------------------------------------------------ reset
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        from mjexplore.maps.catalog import resolve_map
        from mjexplore.world.builder import build_world

        options = options or {}
        c = self.config
        if "map" in options:
            spec = options["map"]
        elif c.map_order == "random":
            spec = c.maps[int(self.np_random.integers(len(c.maps)))]
        else:
            if seed is not None:
                self._episode = 0  # a seeded reset starts the map cycle again: same seed, same episode
            spec = c.maps[self._episode % len(c.maps)]
        self._episode += 1
        episode_seed = int(self.np_random.integers(2**31 - 1))
        world = build_world(resolve_map(spec), c.robots, seed=episode_seed)
        self.exp = Exploration(world, _ExternalGoals(), c.explore, seed=episode_seed)
        self.map_spec = spec
        self._cand = self._candidates()
        self._end_reported = False
        scanned = self.exp.step_scanned.copy()
        return self.observation(), self._info(scanned=scanned, terms=None, executed=None)

    # ----------------------------------------------------------------------------------- candidates
    def _candidates(self) -> Candidates:
        """The team's frontiers; each robot's mask row hides the frontiers that robot gave up on."""
        exp = self.exp
        cfg = exp.config
        cand = candidates_from_classes(
            exp.team_map().classes(), exp.frame, exp.sim.estimated_poses()[:, :2], cfg.navigator.costmap,
            cfg.navigator.snap_radius_m, cfg.frontier_min_size_cells, exp.world.lidar.max_range_m,
            self.config.obs_size)
        return without_given_up(cand, exp.blacklist, cfg.blacklist_radius_m)

    @property
    def candidates(self) -> Candidates | None:
        """The team's choices at the current decision (what the observation and the action mask show)."""
        return self._cand

    def observation(self) -> dict:
        """The team observation of the current decision, as `reset` and `step` return it."""
        obs = self._cand.obs
        return {"map": obs.layers, "scale": np.array([obs.scale_m_per_px], dtype=np.float32)}

    def action_mask(self) -> np.ndarray:
        """(n, S*S) int8, 1 where robot i may choose the pixel (the same as ``info["action_mask"]``)."""
        return handed_out_mask(self._cand.mask)

    # ------------------------------------------------------------------------------------------- step
    def _goals_from_action(self, action) -> tuple[list[Goal | None], np.ndarray]:
        c, cand = self.config, self._cand
        n, s = c.robots, c.obs_size
        action = np.asarray(action, dtype=np.int64).reshape(-1).copy()
        if action.shape != (n,):
            raise InvalidActionError(f"action must hold {n} pixel indices, got shape {np.shape(action)}")
        for i in range(n):
            action[i] = allowed_action(int(action[i]), cand.mask[i], s, c.invalid_action, i,
                                       "allowed by info['action_mask']")
        return assign_goals(action, cand, s)

    def step(self, action):
        return self.step_goals(lambda: self._goals_from_action(action))

    def step_goals(self, choose: Callable[[], tuple[list[Goal | None], np.ndarray]]):
        """`step` with the decision's goals and executed pixels from ``choose()`` instead of a team action.

        ``choose`` is called only when the mission still runs (not on the step that reports an end met in
        `reset`). Views that read actions otherwise (the PettingZoo env, robot by robot) share the team
        env's rewards and episode ends this way.
        """
        if self.exp is None:
            raise RuntimeError("call reset() before step()")
        exp, c = self.exp, self.config
        if exp.done and self._end_reported:
            raise RuntimeError("the episode has ended: call reset()")
        if exp.done:  # the mission ended in reset (its first scans met the goal): this step only says so
            self._end_reported = True
            terms = dict.fromkeys(("explored_m2", "overlap", "distance", "time", "decision"), 0.0)
            terminated = exp.termination_reason in ("coverage", "no_frontiers")
            return (self.observation(), 0.0, terminated, not terminated,
                    self._info(np.zeros_like(exp.step_scanned), terms, self._cand.robot_pixel.copy()))
        goals, executed = choose()
        exp.apply_goals(goals)
        report = exp.run_until_decision()
        # No frontier left ends the MDP (terminated) though the metrics do not call it completed below the goal.
        terminated = exp.done and exp.termination_reason in ("coverage", "no_frontiers")
        truncated = (exp.done and not terminated) or exp.decisions >= c.max_decisions
        self._cand = self._candidates()
        if not exp.done and not self._cand.pixel_to_frontier:
            exp.finish("no_frontiers")  # the team view has no frontier left: the mission is over
            terminated = True
        elif not exp.done and not self._cand.mask[:, list(self._cand.pixel_to_frontier)].any():
            exp.finish("frontiers_given_up")  # frontiers remain, but every robot gave up on all of them
            terminated = exp.termination_reason == "coverage"  # its last scans may have met the goal after all
            truncated = truncated or not terminated
        self._end_reported = terminated or truncated
        terms = self._reward_terms(report)  # after the ends found here: an unfinished mission is charged for it
        reward = float(sum(terms.values()))
        return self.observation(), reward, terminated, truncated, self._info(report.scanned, terms, executed)

    def _reward_terms(self, report) -> dict:
        """The step's reward terms (their sum is the reward) under ``config.reward``."""
        c, exp = self.config, self.exp
        if c.reward == "completion":
            area = max(exp.reachable_cells, 1) * exp.cell_area_m2
            unfinished = exp.done and exp.termination_reason != "coverage"
            left_s = max(exp.time_limit_s - exp.sim.time_s, 0.0) if unfinished else 0.0
            return {
                "explored_m2": c.explore_bonus_s * report.new_free_m2 / area,
                "overlap": -c.new_overlap_weight * c.explore_bonus_s * report.new_overlap_m2 / area,
                "distance": 0.0,
                "time": -report.duration_s - left_s,
                "decision": 0.0,
            }
        pairwise = pair_overlaps(report.scanned) * exp.cell_area_m2  # sum over i<j of |E_i ∩ E_j|
        return {
            "explored_m2": report.new_area_m2,
            "overlap": -c.overlap_weight * pairwise,
            "distance": -float(report.distance_m.sum()),
            "time": -report.duration_s,
            "decision": -c.decision_penalty,
        }

    def _info(self, scanned: np.ndarray, terms: dict | None, executed: np.ndarray | None) -> dict:
        exp = self.exp
        return {
            "action_mask": handed_out_mask(self._cand.mask),
            "reward_terms": terms or {},
            "executed_action": executed,
            "coverage": exp.curve_cov[-1] if exp.curve_cov else 0.0,
            "sim_time_s": exp.sim.time_s,
            "frontiers": len(self._cand.frontier_xy),
            "poses": exp.sim.true_poses(),
            "scanned": scanned,
            "termination_reason": exp.termination_reason,
            "map": self.map_spec,
        }

    def metrics(self) -> dict:
        return self.exp.metrics()

    def render(self):
        from mjexplore.viz.video import RobotMarker, draw_map_panel
        from mjexplore.world.builder import ROBOT_COLORS

        exp = self.exp
        poses = exp.sim.true_poses()
        robots = [RobotMarker(xy=tuple(p[:2]), yaw=float(p[2]), color=ROBOT_COLORS[i % len(ROBOT_COLORS)],
                              goal_xy=None if exp.goals[i] is None else exp.goals[i].xy)
                  for i, p in enumerate(poses)]
        lines = [f"t = {exp.sim.time_s:.1f} s", f"decisions {exp.decisions}"]
        return draw_map_panel(exp.team_map().classes(), exp.frame, 256, robots, self._cand.frontier_xy, [], lines)
