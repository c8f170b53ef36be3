"""Replay of whole episodes: the LSTMs train on decision sequences, and distillation replays the records.

Per step it keeps the observation (bit-packed), the scale, the action mask (bit-packed), the executed
action, the reward and its terms, and — for the distillation step — the robots' poses and the cells each
robot scanned during the step (bit-packed). Saved as one ``.npz`` per buffer, written atomically.
"""

from __future__ import annotations

import io
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch

from mjexplore.errors import MjexploreError
from mjexplore.fileio import atomic_write_bytes


class ReplayError(MjexploreError):
    """A replay file that cannot be read (truncated by a copy, a full disk, another tool's file)."""


@dataclass
class Episode:
    """One episode under construction or stored. ``obs`` etc. have T + 1 entries (the final observation too);
    ``action``, ``reward``, ``done``, ``poses_after``, ``scanned`` have T."""

    map: str
    seed: int
    obs: list[np.ndarray] = field(default_factory=list)
    """packbits of (C, S, S) uint8 layers."""
    scale: list[float] = field(default_factory=list)
    mask: list[np.ndarray] = field(default_factory=list)
    """packbits of (n, S*S) bool."""
    action: list[np.ndarray] = field(default_factory=list)
    reward: list[float] = field(default_factory=list)
    done: list[bool] = field(default_factory=list)
    poses: list[np.ndarray] = field(default_factory=list)
    """(n, 3) poses at each observation (T + 1)."""
    scanned: list[np.ndarray] = field(default_factory=list)
    """packbits of (n, H, W) cells each robot scanned during the step before the observation (T + 1; the first
    is the start's scans)."""
    terms: list[dict] = field(default_factory=list)
    time_s: list[float] = field(default_factory=list)
    """Simulation time of each observation (T + 1): the comm model's clock when records are replayed."""
    hidden: list[np.ndarray] = field(default_factory=list)
    """(2, L, H) float32 per decision (T, or none): the actor's LSTM state (h, c) before it chose the action, so
    that training windows start from the state the actor acted in, not from zero."""
    metrics: dict = field(default_factory=dict)

    def add_obs(self, obs: dict, info: dict) -> None:
        self.obs.append(np.packbits(obs["map"]))
        self.scale.append(float(obs["scale"][0]))
        self.mask.append(np.packbits(info["action_mask"]))
        self.poses.append(np.asarray(info["poses"], dtype=np.float32))
        self.scanned.append(np.packbits(info["scanned"]))
        self.time_s.append(float(info["sim_time_s"]))

    def add_step(self, action: np.ndarray, reward: float, done: bool, terms: dict) -> None:
        self.action.append(np.asarray(action, dtype=np.int64))
        self.reward.append(float(reward))
        self.done.append(bool(done))
        self.terms.append(dict(terms))

    def __len__(self) -> int:
        return len(self.action)


class Batch(NamedTuple):
    """A batch of sequences, T decisions each (obs etc. T + 1)."""

    obs: torch.Tensor
    """(B, T+1, C, S, S) float32."""
    scale: torch.Tensor
    """(B, T+1, 1)."""
    mask: torch.Tensor
    """(B, T+1, n, S*S) bool."""
    action: torch.Tensor
    """(B, T, n) int64."""
    reward: torch.Tensor
    """(B, T)."""
    done: torch.Tensor
    """(B, T) float (1 at a terminal step)."""
    valid: torch.Tensor
    """(B, T) float (0 past an episode's end)."""
    actor_hidden: torch.Tensor | None = None
    """(B, 2, L, H) float32: the acting actor's LSTM state (h, c) at each sequence's first decision (zeros where
    none was stored); None unless asked for."""


class EpisodeBuffer:
    """A FIFO of whole episodes with the shapes to unpack them."""

    def __init__(self, capacity: int, obs_shape: tuple[int, int, int], n_robots: int, map_shape_cells: dict | None = None):
        self.capacity = capacity
        self.obs_shape = tuple(obs_shape)
        self.n = n_robots
        self.episodes: list[Episode] = []
        self.added = 0
        """Episodes ever added (evicted ones included): what a checkpoint's episode counter is compared to."""
        self.map_shapes: dict[str, tuple[int, int]] = dict(map_shape_cells or {})
        """(H, W) of each map's occupancy grid, to unpack ``scanned``."""

    def add(self, episode: Episode, map_shape: tuple[int, int]) -> None:
        if len(episode) == 0:
            self.added += 1  # counted all the same, so counters agree with the learner's episode index
            return
        self.map_shapes[episode.map] = tuple(map_shape)
        self.episodes.append(episode)
        self.added += 1
        if len(self.episodes) > self.capacity:
            self.episodes.pop(0)

    def truncate_to(self, added: int) -> None:
        """Forget the newest episodes beyond ``added`` in all (a replay saved just before a crash, ahead of
        the checkpoint it belongs with)."""
        extra = self.added - added
        if extra > 0:
            del self.episodes[len(self.episodes) - min(extra, len(self.episodes)):]
            self.added = added

    @property
    def steps(self) -> int:
        return sum(len(e) for e in self.episodes)

    def unpack_obs(self, packed: np.ndarray) -> np.ndarray:
        """A stored (bit-packed) team observation as its (C, S, S) 0/1 layers."""
        size = int(np.prod(self.obs_shape))
        return np.unpackbits(packed, count=size).reshape(self.obs_shape)

    def unpack_mask(self, packed: np.ndarray) -> np.ndarray:
        """A stored (bit-packed) action mask as (n, S*S) bool."""
        a = self.obs_shape[1] * self.obs_shape[2]
        return np.unpackbits(packed, count=self.n * a).reshape(self.n, a).astype(bool)

    def scanned(self, episode: Episode, t: int) -> np.ndarray:
        """(n, H, W) bool cells each robot scanned in the step before observation ``t``."""
        h, w = self.map_shapes[episode.map]
        return np.unpackbits(episode.scanned[t], count=self.n * h * w).reshape(self.n, h, w).astype(bool)

    def sample(self, batch_size: int, seq_len: int, rng: np.random.Generator, hidden_shape: tuple[int, int] | None = None
               ) -> Batch:
        """Sequences starting at uniformly drawn steps (episodes weighted by length), padded past their end; with
        ``hidden_shape`` (L, H), also the stored actor states at their starts (`Batch.actor_hidden`)."""
        lengths = np.array([len(e) for e in self.episodes], dtype=np.float64)
        which = rng.choice(len(self.episodes), size=batch_size, p=lengths / lengths.sum())
        c, s, _ = self.obs_shape
        a = s * s
        obs = np.zeros((batch_size, seq_len + 1, c, s, s), np.float32)
        scale = np.ones((batch_size, seq_len + 1, 1), np.float32)
        mask = np.ones((batch_size, seq_len + 1, self.n, a), bool)
        action = np.zeros((batch_size, seq_len, self.n), np.int64)
        reward = np.zeros((batch_size, seq_len), np.float32)
        done = np.zeros((batch_size, seq_len), np.float32)
        valid = np.zeros((batch_size, seq_len), np.float32)
        hidden = np.zeros((batch_size, 2, *hidden_shape), np.float32) if hidden_shape is not None else None
        for b, k in enumerate(which):
            ep = self.episodes[k]
            start = int(rng.integers(len(ep)))
            if hidden is not None and start < len(ep.hidden):
                hidden[b] = ep.hidden[start]
            for j in range(seq_len + 1):
                t = min(start + j, len(ep))
                obs[b, j] = self.unpack_obs(ep.obs[t])
                scale[b, j, 0] = ep.scale[t]
                mask[b, j] = self.unpack_mask(ep.mask[t])
                if j < seq_len and start + j < len(ep):
                    action[b, j] = ep.action[t]
                    reward[b, j] = ep.reward[t]
                    done[b, j] = float(ep.done[t])
                    valid[b, j] = 1.0
        t = torch.from_numpy
        return Batch(t(obs), t(scale), t(mask), t(action), t(reward), t(done), t(valid),
                     t(hidden) if hidden is not None else None)

    # ------------------------------------------------------------------------------------ persistence
    def save(self, path: str | Path) -> None:
        """All episodes in one ``.npz`` (ragged lists flattened with offsets), written atomically."""
        arrays: dict[str, np.ndarray] = {
            "meta_obs_shape": np.array(self.obs_shape), "meta_n": np.array(self.n),
            "meta_capacity": np.array(self.capacity), "meta_added": np.array(self.added),
        }
        for k, ep in enumerate(self.episodes):
            p = f"e{k}_"
            arrays[p + "obs"] = np.stack(ep.obs)
            arrays[p + "scale"] = np.array(ep.scale, np.float32)
            arrays[p + "mask"] = np.stack(ep.mask)
            arrays[p + "action"] = np.stack(ep.action)
            arrays[p + "reward"] = np.array(ep.reward, np.float32)
            arrays[p + "done"] = np.array(ep.done, bool)
            arrays[p + "poses"] = np.stack(ep.poses)
            arrays[p + "scanned"] = np.stack(ep.scanned)
            arrays[p + "time_s"] = np.array(ep.time_s, np.float64)
            arrays[p + "map"] = np.array(ep.map)
            arrays[p + "seed"] = np.array(ep.seed)
            arrays[p + "map_shape"] = np.array(self.map_shapes[ep.map])
            arrays[p + "terms"] = np.array([[t.get(n, 0.0) for n in TERM_NAMES] for t in ep.terms], np.float32)
            if ep.hidden:
                arrays[p + "hidden"] = np.stack(ep.hidden).astype(np.float32)
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        atomic_write_bytes(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> "EpisodeBuffer":
        """The buffer saved in ``path``.

        Raises:
            ReplayError: the file is missing, truncated or corrupt, or not a replay (one line naming it).
        """
        try:
            return cls._load(path)
        except FileNotFoundError:
            raise ReplayError(f"{path}: no such replay file") from None
        except (OSError, EOFError, ValueError, KeyError, TypeError, zipfile.BadZipFile, zlib.error) as exc:
            raise ReplayError(f"{path}: the replay is damaged or not a replay ({type(exc).__name__}: "
                              f"{' '.join(str(exc).split())})") from None

    @classmethod
    def _load(cls, path: str | Path) -> "EpisodeBuffer":
        # Our own file object: np.load leaks the one it opens when the zip is damaged.
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
            buf = cls(int(z["meta_capacity"]), tuple(int(v) for v in z["meta_obs_shape"]), int(z["meta_n"]))
            buf.added = int(z["meta_added"]) if "meta_added" in z else 0
            k = 0
            while f"e{k}_obs" in z:
                p = f"e{k}_"
                ep = Episode(map=str(z[p + "map"]), seed=int(z[p + "seed"]))
                ep.obs = list(z[p + "obs"])
                ep.scale = [float(v) for v in z[p + "scale"]]
                ep.mask = list(z[p + "mask"])
                ep.action = list(z[p + "action"])
                ep.reward = [float(v) for v in z[p + "reward"]]
                ep.done = [bool(v) for v in z[p + "done"]]
                ep.poses = list(z[p + "poses"])
                ep.scanned = list(z[p + "scanned"])
                ep.time_s = [float(v) for v in z[p + "time_s"]]
                ep.terms = [dict(zip(TERM_NAMES, map(float, row))) for row in z[p + "terms"]]
                ep.hidden = list(z[p + "hidden"]) if p + "hidden" in z else []
                buf.episodes.append(ep)
                buf.map_shapes[ep.map] = tuple(int(v) for v in z[p + "map_shape"])
                k += 1
        return buf


TERM_NAMES = ("explored_m2", "overlap", "distance", "time", "decision")
