"""DME-DRL (He et al. 2020), the paper's learned baseline: per-robot actors that choose one of eight sectors
(`mjexplore.decision.sectors`) from their own map, and a centralised critic (training only) that reads a short
history of the team's map and every robot's action.

Our own implementation from the paper and its public code's design, not a port: the maps are our
observations (`build_observation`, cropped around what is known and scaled to ``obs_size``), and one actor
network is shared by the team's robots (each acts on its own view), which MADDPG allows and a CPU favours.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from mjexplore.decision.observation import build_observation
from mjexplore.decision.sectors import N_SECTORS, SECTOR_FEATURES, SectorChoices, sector_choices
from mjexplore.decision.selectors.base import Goal, GoalSelector, RobotView
from mjexplore.errors import MjexploreError
from mjexplore.policies.networks import SerializableConfig, log_scale, masked_policy

ACTOR_CHANNELS = 6
"""The actor's layers: unknown, free, obstacle, frontier centres, itself, its teammates where last heard."""
FRAME_CHANNELS = 5
"""A critic frame's layers: the team's unknown, free, obstacle, frontier centres, and every robot."""
DMEDRL_FORMAT = "mjexplore-dmedrl-3"


@dataclass(frozen=True)
class DmeDrlConfig(SerializableConfig):
    """The networks' sizes (stored in checkpoints)."""

    n_robots: int = 3
    obs_size: int = 64
    """Side of the actor's and the critic's map images (DME-DRL: 100)."""
    channels: tuple[int, ...] = (16, 32, 32)
    """Widths of the stride-2 convolutions of each encoder."""
    hidden: int = 128
    """Width of the encoders' output, the critic's LSTM and its MLP."""
    history: int = 6
    """Team map frames the critic reads (DME-DRL: 6)."""
    n_sectors: int = N_SECTORS
    redecide_after_new_m2: float = 40.0
    """A move is cut short once the robot revealed this much new area (DME-DRL: 3600 of 40 000 cells, 9 % of
    its maps; 40 m² is about 9 % of a 32 x 32 m floor's free area, the training maps' size)."""

    def __post_init__(self) -> None:
        from mjexplore.validation import require_int, require_positive

        require_int(self, "n_robots", "obs_size", "hidden", "history", "n_sectors", minimum=1)
        require_positive(self, "redecide_after_new_m2", allow_inf=True)
        if not self.channels or min(self.channels) < 1 or self.obs_size >> len(self.channels) < 1:
            raise ValueError(f"DmeDrlConfig.channels must be widths >= 1 that halve a {self.obs_size} px map, "
                             f"got {self.channels}")


def _encoder(in_channels: int, config: DmeDrlConfig) -> tuple[nn.Module, int]:
    layers, c = [], in_channels
    for width in config.channels:
        layers += [nn.Conv2d(c, width, 3, stride=2, padding=1), nn.ReLU()]
        c = width
    size = config.obs_size
    for _ in config.channels:
        size = (size + 1) // 2
    return nn.Sequential(*layers, nn.Flatten()), c * size * size


class SectorActor(nn.Module):
    """A robot's local map and its sectors' features (`SectorChoices.features`) -> masked logits over its sectors.

    The map is the DME-DRL paper's input; the per-sector frontier distances are its public code's (an MLP over
    them alone). Both together let the actor see which sector holds what without learning the sectors' geometry
    from pixels."""

    def __init__(self, config: DmeDrlConfig):
        super().__init__()
        self.config = config
        self.encoder, flat = _encoder(ACTOR_CHANNELS, config)
        self.head = nn.Sequential(nn.Linear(flat + 1 + config.n_sectors * SECTOR_FEATURES, config.hidden), nn.ReLU(),
                                  nn.Linear(config.hidden, config.hidden), nn.ReLU(),
                                  nn.Linear(config.hidden, config.n_sectors))

    def forward(self, obs: torch.Tensor, scale: torch.Tensor, feat: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """obs (B, 6, S, S), scale (B, 1) metres per pixel, feat (B, K, F), mask (B, K) bool -> (B, K) masked
        logits."""
        z = torch.cat([self.encoder(obs), log_scale(scale), feat.flatten(1)], dim=1)
        return masked_policy(self.head(z), mask)[0]


class SectorCritic(nn.Module):
    """The team's last ``history`` map frames, every robot's sector features now and its action (distribution) ->
    each robot's Q (MADDPG's critic per agent, here one network with a head per robot, as each robot earns its own
    reward). The features tell the critic which robot faces what; the merged frames alone do not say which robot
    is where."""

    def __init__(self, config: DmeDrlConfig):
        super().__init__()
        self.config = config
        self.encoder, flat = _encoder(FRAME_CHANNELS, config)
        self.frame_fc = nn.Sequential(nn.Linear(flat + 1, config.hidden), nn.ReLU())
        self.lstm = nn.LSTM(config.hidden, config.hidden, batch_first=True)
        per_robot = config.n_robots * config.n_sectors * (1 + SECTOR_FEATURES)
        self.head = nn.Sequential(nn.Linear(config.hidden + per_robot, config.hidden), nn.ReLU(),
                                  nn.Linear(config.hidden, config.hidden), nn.ReLU(),
                                  nn.Linear(config.hidden, config.n_robots))

    def encode(self, frames: torch.Tensor, scales: torch.Tensor) -> torch.Tensor:
        """frames (B, T, 5, S, S), scales (B, T, 1) -> (B, hidden): the history's summary (the costly part)."""
        b, t = frames.shape[:2]
        z = self.frame_fc(torch.cat([self.encoder(frames.flatten(0, 1)), log_scale(scales.flatten(0, 1))], dim=1))
        h, _ = self.lstm(z.view(b, t, -1))
        return h[:, -1]

    def q(self, h: torch.Tensor, feat: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """h (B, hidden) from `encode`, feat (B, n, K, F), actions (B, n, K) one-hot or probabilities -> (B, n)."""
        return self.head(torch.cat([h, torch.cat([feat, actions.unsqueeze(-1)], dim=-1).flatten(1)], dim=1))

    def forward(self, frames: torch.Tensor, scales: torch.Tensor, feat: torch.Tensor, actions: torch.Tensor
                ) -> torch.Tensor:
        """(B, n) each robot's Q; see `encode` and `q`."""
        return self.q(self.encode(frames, scales), feat, actions)


def robot_layers(layers: np.ndarray, own: int | None) -> np.ndarray:
    """The map layers of an observation with its robot layers folded: (4 + n) -> (5 or 6, S, S); with ``own``, that
    robot's layer then every other robot's in one, else every robot's in one."""
    robots = layers[4:]
    if own is None:
        return np.concatenate([layers[:4], robots.max(axis=0, keepdims=True)])
    others = np.delete(robots, own, axis=0)
    rest = others.max(axis=0, keepdims=True) if len(others) else np.zeros_like(robots[:1])
    return np.concatenate([layers[:4], robots[own:own + 1], rest])


def actor_input(view: RobotView, size: int) -> tuple[np.ndarray, float]:
    """(6, S, S) uint8 layers and metres per pixel of ``view.index``'s own map, teammates where last heard."""
    known = np.isfinite(view.teammate_xy).all(axis=1)
    known[view.index] = True
    xy = np.concatenate([view.pose[None, :2], view.teammate_xy[known & (np.arange(view.n_robots) != view.index)]])
    obs = build_observation(view.classes, view.frame, view.centres_xy, xy, size)
    return robot_layers(obs.layers, 0), obs.scale_m_per_px


def team_frame(classes: np.ndarray, frame, centres_xy: np.ndarray, robot_xy: np.ndarray, size: int
               ) -> tuple[np.ndarray, float]:
    """(5, S, S) uint8 layers and metres per pixel of the team's map (the critic's frame)."""
    obs = build_observation(classes, frame, centres_xy, robot_xy, size)
    return robot_layers(obs.layers, None), obs.scale_m_per_px


@torch.no_grad()
def sector_logits(actor: SectorActor, layers: np.ndarray, scale: float, choices: SectorChoices) -> torch.Tensor:
    """(K,) masked logits of one robot's input (`actor_input`) and sector choices."""
    return actor(torch.from_numpy(layers)[None].float(), torch.tensor([[scale]], dtype=torch.float32),
                 torch.from_numpy(choices.features())[None], torch.from_numpy(choices.mask)[None])[0]


def act(actor: SectorActor, view: RobotView, rng: np.random.Generator | None = None
        ) -> tuple[int | None, SectorChoices]:
    """The actor's sector for ``view`` (None when every sector is masked) and its choices: drawn from its policy
    with ``rng``, else the greedy one."""
    choices = sector_choices(view, actor.config.n_sectors)
    if not choices.mask.any():
        return None, choices
    layers, scale = actor_input(view, actor.config.obs_size)
    logits = sector_logits(actor, layers, scale, choices)
    if rng is None:
        return int(logits.argmax()), choices
    p = torch.softmax(logits.double(), 0).numpy()
    return int(rng.choice(len(p), p=p / p.sum())), choices


def save_actor(path: str | Path, actor: SectorActor, extra: dict | None = None) -> Path:
    from mjexplore.policies.checkpoint import save_checkpoint

    return save_checkpoint(path, {"format": DMEDRL_FORMAT, "config": actor.config.to_dict(),
                                  "actor": actor.state_dict(), **(extra or {})})


def load_actor(path: str | Path, n_robots: int | None = None) -> SectorActor:
    """The actor of a DME-DRL checkpoint (a training checkpoint or a best.pt)."""
    from mjexplore.policies.checkpoint import load_checkpoint

    payload = load_checkpoint(path, DMEDRL_FORMAT)
    config = DmeDrlConfig.from_dict(payload["config"])
    if n_robots is not None and config.n_robots != n_robots:
        raise MjexploreError(f"{path}: a DME-DRL checkpoint for {config.n_robots} robots, not {n_robots}")
    actor = SectorActor(config)
    actor.load_state_dict(payload["actor"])
    return actor.eval()


class DmeDrlPlanner(GoalSelector):
    """DME-DRL's actors: every robot draws a sector from its policy on its own map (as DME-DRL's evaluation,
    ``eval_drl.py``, samples its actors; the mission's seed makes the draws repeatable), under the comm model
    like every planner. ``greedy`` takes the most probable sector instead."""

    name = "dmedrl"

    def __init__(self, checkpoint: str | Path | None = None, n_robots: int | None = None,
                 actor: SectorActor | None = None, greedy: bool = False):
        """``checkpoint`` (default: the shipped one for the team size), or a live ``actor`` (validation)."""
        self._path = checkpoint
        self.actor = actor
        self.greedy = greedy
        self.redecide_after_new_m2 = (actor.config if actor is not None else DmeDrlConfig(n_robots=1)
                                      ).redecide_after_new_m2

    def reset(self, n_robots: int, rng: np.random.Generator) -> None:
        from mjexplore.policies.planners import checkpoint_for

        super().reset(n_robots, rng)
        if self.actor is None or self.actor.config.n_robots != n_robots:
            self.actor = load_actor(checkpoint_for(self._path, "dmedrl", n_robots), n_robots=n_robots)
        self.redecide_after_new_m2 = self.actor.config.redecide_after_new_m2

    def choose(self, view: RobotView) -> Goal | None:
        sector, choices = act(self.actor, view, None if self.greedy else self.rng)
        return None if sector is None else choices.goal(sector)


__all__ = ["DMEDRL_FORMAT", "DmeDrlConfig", "DmeDrlPlanner", "SectorActor", "SectorCritic", "act", "actor_input", "sector_logits",
           "load_actor", "save_actor", "team_frame"]
