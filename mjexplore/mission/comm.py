"""Communication model: who can talk to whom, when (paper 3.1 and 5).

Robots exchange maps, positions and goals only within ``range_m`` and only when a link attempt succeeds.
Every ``period_s`` each robot that is not in an outage makes one attempt; it succeeds with probability
``success_prob``. A robot whose attempt fails cannot communicate for ``outage_s`` (the paper's 5 s).
Two robots are linked in a round when both succeeded and they are within range (direct links only, no
relaying within a round: what a robot learns from a teammate's teammates arrives a round later).
With ``full`` set every pair is linked every round (the centralized case).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjexplore.validation import require_nonnegative, require_positive, require_prob


@dataclass(frozen=True)
class CommConfig:
    """Link model of the team."""

    range_m: float = 30.0
    """Maximum distance of a link (d_c in the paper)."""
    success_prob: float = 0.8
    """Probability that one link attempt of a robot succeeds."""
    outage_s: float = 5.0
    """A robot whose attempt failed stays silent this long."""
    period_s: float = 1.0
    """Time between exchange rounds."""
    full: bool = False
    """Full communication: every pair linked every round, whatever the range or luck."""

    def __post_init__(self) -> None:
        require_prob(self, "success_prob")
        require_nonnegative(self, "range_m", allow_inf=True)  # inf: no range limit
        require_nonnegative(self, "outage_s")
        require_positive(self, "period_s")


@dataclass(frozen=True)
class CommRound:
    """The outcome of one exchange round.

    Attributes:
        time_s: when it happened.
        links: (N, N) bool, symmetric, False on the diagonal.
        attempted: (N,) bool, robots that tried (not in an outage).
        succeeded: (N,) bool, robots whose attempt succeeded.
    """

    time_s: float
    links: np.ndarray
    attempted: np.ndarray
    succeeded: np.ndarray

    def pairs(self) -> list[tuple[int, int]]:
        """Linked pairs (i < j)."""
        rows, cols = np.nonzero(np.triu(self.links, 1))
        return list(zip(rows.tolist(), cols.tolist()))


class CommModel:
    """Seeded link outcomes and the team's message/byte counters."""

    def __init__(self, n_robots: int, config: CommConfig, rng: np.random.Generator):
        self.n = n_robots
        self.config = config
        self.rng = rng
        self.silent_until_s = np.full(n_robots, -np.inf)
        self.next_round_s = 0.0
        self.attempts = 0
        self.failures = 0
        self.messages = 0
        self.bytes = 0
        self.last_round: CommRound | None = None

    def due(self, now_s: float) -> bool:
        return now_s + 1e-9 >= self.next_round_s

    def round(self, now_s: float, positions_xy: np.ndarray) -> CommRound:
        """Run one exchange round at ``now_s`` for robots at ``positions_xy`` ((N, 2) world metres)."""
        n, cfg = self.n, self.config
        self.next_round_s = now_s + cfg.period_s
        if cfg.full:
            links = ~np.eye(n, dtype=bool)
            everyone = np.ones(n, dtype=bool)
            self.last_round = CommRound(now_s, links, everyone, everyone)
            return self.last_round
        attempted = self.silent_until_s <= now_s + 1e-9
        draws = self.rng.random(n)  # drawn for every robot every round, so outcomes do not shift with outages
        succeeded = attempted & (draws < cfg.success_prob)
        failed = attempted & ~succeeded
        self.silent_until_s[failed] = now_s + cfg.outage_s
        self.attempts += int(attempted.sum())
        self.failures += int(failed.sum())
        pos = np.asarray(positions_xy, dtype=np.float64).reshape(n, 2)
        dist = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=-1)
        links = succeeded[:, None] & succeeded[None, :] & (dist <= cfg.range_m)
        np.fill_diagonal(links, False)
        self.last_round = CommRound(now_s, links, attempted, succeeded)
        return self.last_round

    def count(self, messages: int, nbytes: int) -> None:
        """Account for messages sent over the links of a round."""
        self.messages += messages
        self.bytes += nbytes
