"""Labelled decisions for imitation: what a student saw at each of its decisions and the expert's pixel there.

Stored compactly because DAgger keeps every decision of every iteration: observation layers and action masks
bit-packed, feature values only at the pixels that have any (frontier centres). A sample whose expert gave no
pixel the student may choose keeps its place in the student's decision sequence (its recurrent state stepped)
with weight 0, so that training steps the network exactly as acting did. An expert that scores its candidates
(the rollout expert) may add a soft label: a distribution over up to `SOFT_WIDTH` pixels, which tells the student
how much each choice costs instead of only which is best.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mjexplore.decision.candidates import LocalCandidates
from mjexplore.decision.features import FEATURE_LAYERS
from mjexplore.decision.observation import N_MAP_LAYERS, OBS_SIZE
from mjexplore.errors import MjexploreError
from mjexplore.fileio import atomic_write_bytes

N_FEATURES = len(FEATURE_LAYERS)
LABEL_STREAM = 1
"""Seeds which decisions are labelled (with the episode's seed), apart from the expert/network mixing."""
REHEARSE_STREAM = 2
"""Seeds which of a rehearsed run's labels a run keeps (`DaggerConfig.rehearse_share`, with the run's seed)."""
SOFT_WIDTH = 8
"""Pixels a soft label may spread over (padded with probability 0)."""


class Decision(NamedTuple):
    """One robot's decision: its candidates as the student saw them and the expert's label."""

    obs: np.ndarray
    """packbits of the (4 + n, S, S) layers."""
    mask: np.ndarray
    """packbits of the (S*S,) action mask."""
    scale: float
    label: int
    """Flat pixel of the expert's choice (0 where ``weight`` is 0)."""
    weight: float
    robot: int
    episode: int
    step: int
    feat_px: np.ndarray
    """(K,) flat pixels where some feature layer is non-zero (or a frontier centre is drawn)."""
    feat_val: np.ndarray
    """(K, 5) the feature values there."""
    soft_px: np.ndarray
    """(SOFT_WIDTH,) int32 flat pixels of the soft label (see ``soft_p``)."""
    soft_p: np.ndarray
    """(SOFT_WIDTH,) float32 their target probabilities; all 0 for a hard label (``label`` only)."""

    @classmethod
    def of(cls, cand: LocalCandidates, label: int | None, robot: int, episode: int, step: int,
           soft: tuple[np.ndarray, np.ndarray] | None = None) -> Decision:
        flat = cand.features.reshape(N_FEATURES, -1)
        px = np.flatnonzero(flat.any(axis=0) | cand.obs.layers[3].reshape(-1).astype(bool))
        soft_px, soft_p = np.zeros(SOFT_WIDTH, np.int32), np.zeros(SOFT_WIDTH, np.float32)
        if soft is not None and label is not None:
            soft_px[: len(soft[0])], soft_p[: len(soft[1])] = soft
        return cls(np.packbits(cand.obs.layers), np.packbits(cand.mask), cand.obs.scale_m_per_px,
                   0 if label is None else label, 0.0 if label is None else 1.0, robot, episode, step, px,
                   flat[:, px].T, soft_px, soft_p)


FIELDS = ("obs", "mask", "scale", "label", "weight", "robot", "episode", "step", "feat_start", "feat_px", "feat_val",
          "soft_px", "soft_p")
SOFT_FIELDS = ("soft_px", "soft_p")
"""Absent from chunks stored before soft labels: read as hard labels."""


def soft_label(scored: list[tuple[int | None, float]], tau: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Target probabilities over the pixels of ``scored`` (pixel, score) pairs, the score higher for better (e.g.
    minus the completion time in seconds): a softmax at temperature ``tau`` over the `SOFT_WIDTH` best pixels, each
    at its best score (so the most likely is the best), the best first; None without two finite scores. A pixel
    of None (a choice the student may not make) is left out."""
    best: dict[int, float] = {}
    for p, s in scored:
        if p is not None and np.isfinite(s) and s > best.get(p, -np.inf):
            best[p] = float(s)
    keep = sorted(best.items(), key=lambda ps: -ps[1])[:SOFT_WIDTH]
    if len(keep) < 2:
        return None
    px, s = np.array([p for p, _ in keep], np.int32), np.array([s for _, s in keep], np.float64)
    w = np.exp((s - s.max()) / tau)
    return px, (w / w.sum()).astype(np.float32)


def chunk_arrays(decisions: list[Decision]) -> dict[str, np.ndarray]:
    """The arrays of a chunk of decisions (see `ImitationData`)."""
    px = [d.feat_px for d in decisions]
    return {
        "obs": np.stack([d.obs for d in decisions]), "mask": np.stack([d.mask for d in decisions]),
        "scale": np.array([d.scale for d in decisions], np.float32),
        "weight": np.array([d.weight for d in decisions], np.float32),
        **{k: np.array([getattr(d, k) for d in decisions], np.int64) for k in ("label", "robot", "episode", "step")},
        "feat_start": np.concatenate([[0], np.cumsum([len(p) for p in px])]).astype(np.int64),
        "feat_px": np.concatenate(px).astype(np.int32),
        "feat_val": np.concatenate([d.feat_val for d in decisions]).astype(np.float16),
        "soft_px": np.stack([d.soft_px for d in decisions]), "soft_p": np.stack([d.soft_p for d in decisions]),
    }


def save_chunk(path: Path, arrays: dict[str, np.ndarray]) -> None:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def load_chunk(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in FIELDS if k in z.files or k not in SOFT_FIELDS}
    n = arrays["label"].shape[0]
    arrays.setdefault("soft_px", np.zeros((n, SOFT_WIDTH), np.int32))
    arrays.setdefault("soft_p", np.zeros((n, SOFT_WIDTH), np.float32))
    return arrays


class ImitationData:
    """Labelled decisions in memory, read as `mjexplore.learning.distill.window_loss` reads a dataset.

    Arrays (N samples): ``obs`` (N, P) uint8, ``mask`` (N, Q) uint8, ``scale`` and ``weight`` (N,) float32,
    ``label``, ``robot``, ``episode``, ``step`` (N,) int64; ``feat_start`` (N + 1,) offsets into ``feat_px`` (M,)
    int32 flat pixels and ``feat_val`` (M, 5) float16.
    """

    def __init__(self, arrays: dict[str, np.ndarray], n_robots: int, size: int = OBS_SIZE):
        self.arrays = arrays
        self.n_robots = n_robots
        self.size = size
        self.obs_shape = (N_MAP_LAYERS + n_robots + N_FEATURES, size, size)

    @classmethod
    def concat(cls, chunks: list[dict[str, np.ndarray]], n_robots: int) -> ImitationData:
        if not chunks:
            raise MjexploreError("no labelled decisions collected yet")
        arrays = {k: np.concatenate([c[k] for c in chunks]) for k in FIELDS if k != "feat_start"}
        starts, base = [], 0
        for c in chunks:
            starts.append(c["feat_start"][:-1] + base)
            base += int(c["feat_start"][-1])
        arrays["feat_start"] = np.concatenate(starts + [np.array([base], np.int64)])
        return cls(arrays, n_robots)

    def __len__(self) -> int:
        return int(self.arrays["label"].shape[0])

    def sequences(self, robots: list[int]) -> list[np.ndarray]:
        """Sample indices of each (episode, robot) decision sequence of ``robots``, each in step order."""
        out = []
        for r in robots:
            idx = np.flatnonzero(self.arrays["robot"] == r)
            if idx.size:
                cuts = np.flatnonzero(np.diff(self.arrays["episode"][idx])) + 1
                out += np.split(idx, cuts)
        return out

    def observations(self, idx: np.ndarray) -> np.ndarray:
        """(K, C, S, S) float32 inputs of samples ``idx``: the layers, then the feature layers."""
        c_obs = N_MAP_LAYERS + self.n_robots
        out = np.zeros((len(np.asarray(idx)), *self.obs_shape), dtype=np.float32)
        out[:, :c_obs] = self.layers(idx)
        self.features(idx, out=out[:, c_obs:])
        return out

    def layers(self, idx: np.ndarray) -> np.ndarray:
        """(K, 4 + n, S, S) uint8 observation layers of samples ``idx``."""
        idx = np.asarray(idx)
        c_obs, s = N_MAP_LAYERS + self.n_robots, self.size
        return np.unpackbits(self.arrays["obs"][idx], axis=1, count=c_obs * s * s).reshape(len(idx), c_obs, s, s)

    def features(self, idx: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """(K, 5, S, S) float32 feature layers of samples ``idx`` (written into ``out`` when given)."""
        idx = np.asarray(idx)
        s = self.size
        if out is None:
            out = np.zeros((len(idx), N_FEATURES, s, s), dtype=np.float32)
        # Every sample's sparse entries at once: (row, entry) pairs from the offsets, no loop over samples.
        starts, ends = self.arrays["feat_start"][idx], self.arrays["feat_start"][idx + 1]
        counts = ends - starts
        rows = np.repeat(np.arange(len(idx)), counts)
        entries = np.repeat(starts - np.cumsum(counts) + counts, counts) + np.arange(int(counts.sum()))
        feats = out.reshape(len(idx), N_FEATURES, s * s)
        feats[rows, :, self.arrays["feat_px"][entries]] = self.arrays["feat_val"][entries]
        return out

    def masks(self, idx: np.ndarray) -> np.ndarray:
        return np.unpackbits(self.arrays["mask"][np.asarray(idx)], axis=1, count=self.size**2).astype(bool)

    def soft_targets(self, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(K, SOFT_WIDTH) pixels and probabilities of samples ``idx``'s soft labels, the probability 1 on the
        hard label where a sample has none."""
        idx = np.asarray(idx)
        px, p = self.arrays["soft_px"][idx].copy(), self.arrays["soft_p"][idx].copy()
        hard = p.sum(axis=1) == 0
        px[hard, 0], p[hard, 0] = self.arrays["label"][idx][hard], 1.0
        return px, p
