"""Distillation dataset (paper 3.4.1): the MR-SAC records replayed under limited communication, no new interaction.

Per recorded episode and per *view* (one seeded draw of link outcomes; a record yields ``views_per_record`` views):

1. **Knowledge replay.** Robot i knows its own scanned cells (``EpisodeBuffer.scanned``) up to observation t,
   plus what a teammate knew when a link i <-> j succeeded. The links are replayed with `CommModel` itself
   (range, success probability, 5 s outage after a failed attempt) on the recorded clock: exchange rounds fall
   every ``period_s`` from t = 0; the rounds whose times lie in ``(time_s[t-1], time_s[t]]`` run after the scans
   of step t are added, on the poses of observation t (the records hold nothing finer). As online, a round swaps
   what each robot knew *before* it (direct links only). Knowledge is a boolean mask per robot; its classes are
   the truth's (free -> FREE, wall -> OCCUPIED) where known, UNKNOWN elsewhere. Teammate positions known to
   robot i are their poses at its last link with them; its own is exact.
2. **Local observation.** Built by `mjexplore.decision.candidates.candidates_from_view`, the very function the robots
   use online, from a `RobotView` of the replayed knowledge. Frontiers come from `find_frontiers` on the
   local classes with ``reachable=None``: the records hold no costmaps, so a frontier the robot could not reach
   online (behind a gap narrower than the robot) can be a label here; the online view also drops blacklisted
   goals, which the records do not hold either.
3. **Label.** The teacher (the MR-SAC actor, eval mode, its LSTM run over the episode's decisions in order) reads
   the recorded team observation; its most probable pixel a_m^i is turned into a world point with the geometry
   of the global observation, which is rebuilt by `build_observation` from the union of everyone's scanned
   cells (the same crop and scale as the recorded one; `global_observation`). The label a_p^i is the pixel, in
   robot i's local observation, of the local frontier centre nearest (Euclidean, world) to that point (a
   teacher's "stay" thus becomes the local frontier nearest the robot; students learn to move). Robots whose
   local map has no frontier at a step give no sample. Only decision steps (not the final observation) are used.
   The recorded team observations are unpacked with the buffer's own unpackers (``EpisodeBuffer.unpack_obs/unpack_mask``).

Storage: one chunk per (episode, view), ``chunks/e{episode:05d}_v{view:03d}.npz`` written atomically, holding
all robots' samples ordered by robot then step (so each (episode, view, robot) is a contiguous sequence in step
order, as the recurrent students train on them); observations and masks bit-packed. ``manifest.json`` (atomic)
lists the parameters and the chunks. Generation resumes: existing chunks are kept, missing ones regenerated.
"""

from __future__ import annotations

import dataclasses
import functools
import io
import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from mjexplore.mission.comm import CommConfig, CommModel
from mjexplore.decision.candidates import LocalCandidates, candidates_from_view
from mjexplore.errors import MjexploreError
from mjexplore.fileio import atomic_write_bytes, atomic_write_json, sha256_file
from mjexplore.mapping.frontiers import ROUGH_GAIN_RAYS, Frontier, find_frontiers
from mjexplore.world.lidar import LidarConfig
from mjexplore.mapping.cells import FREE, OCCUPIED, UNKNOWN
from mjexplore.mapping.occupancy import OccupancyConfig, OccupancyMap
from mjexplore.maps.catalog import resolve_map
from mjexplore.maps.grid import GridMap
from mjexplore.planning.reach import nearest_index
from mjexplore.decision.observation import Observation, build_observation
from mjexplore.policies.checkpoint import load_actor
from mjexplore.policies.networks import Actor
from mjexplore.decision.selectors.base import RobotView
from mjexplore.learning.replay import Episode, EpisodeBuffer

DATA_FORMAT = "mjexplore-distill-data-1"
MANIFEST = "manifest.json"
CHUNKS = "chunks"
RECORDS = "replay.npz"

FRONTIER_MIN_SIZE_CELLS = 4
"""As `ExploreConfig.frontier_min_size_cells`: the clusters the robots consider online."""
_TEACHER_CHUNK = 32
"""Decisions per teacher forward pass (the LSTM state is carried between passes)."""


# ------------------------------------------------------------------------------------------------ truth, geometry
@dataclass(frozen=True)
class RecordedMap:
    """A record's building at the occupancy resolution.

    Attributes:
        frame: the occupancy maps' frame (`OccupancyMap.for_grid`).
        truth: (H, W) int8 class of every cell (FREE or OCCUPIED).
    """

    frame: GridMap
    truth: np.ndarray

    def classes(self, known: np.ndarray) -> np.ndarray:
        """(H, W) int8: the truth where ``known`` ((H, W) bool), UNKNOWN elsewhere."""
        return np.where(known, self.truth, np.int8(UNKNOWN)).astype(np.int8)


@functools.lru_cache(maxsize=8)
def recorded_map(spec: str, shape: tuple[int, int]) -> RecordedMap:
    """The truth of map ``spec`` upsampled to the occupancy grid of the records, whose shape ``shape`` gives their
    resolution (a whole number of grid cells per map cell, the same on both axes: checked)."""
    grid = resolve_map(spec)
    factor = shape[0] // grid.occupied.shape[0]
    if factor < 1 or tuple(shape) != (grid.occupied.shape[0] * factor, grid.occupied.shape[1] * factor):
        raise MjexploreError(f"map {spec!r} ({grid.occupied.shape} cells) cannot give the records' {tuple(shape)} "
                             "occupancy grid; was the map file changed since the records were made?")
    occupied = np.repeat(np.repeat(grid.occupied, factor, axis=0), factor, axis=1)
    truth = np.where(occupied, np.int8(OCCUPIED), np.int8(FREE)).astype(np.int8)
    frame = OccupancyMap.for_grid(grid, OccupancyConfig(resolution_m=grid.cell_size_m / factor)).frame
    return RecordedMap(frame, truth)


def frontiers_of(classes: np.ndarray, frame: GridMap) -> list[Frontier]:
    """The frontiers of ``classes`` as the robots find them online, but with ``reachable=None`` (largest first)."""
    return find_frontiers(classes, frame, FRONTIER_MIN_SIZE_CELLS, reachable=None,
                          max_range_m=LidarConfig().max_range_m, n_rays=ROUGH_GAIN_RAYS)


def frontier_centres(classes: np.ndarray, frame: GridMap) -> np.ndarray:
    """(F, 2) float64 world centres of `frontiers_of` ``classes``."""
    return np.array([f.centre_xy for f in frontiers_of(classes, frame)], dtype=np.float64).reshape(-1, 2)


def global_observation(world: RecordedMap, known_union: np.ndarray, robot_xy: np.ndarray, size: int) -> Observation:
    """The team (teacher) observation rebuilt from the union of everyone's scanned cells.

    Its crop and scale are those of the recorded observation (the crop is the known cells' box); map pixels may
    differ where the recorded log-odds map was undecided about a cell the truth knows.
    """
    classes = world.classes(known_union)
    return build_observation(classes, world.frame, frontier_centres(classes, world.frame), robot_xy, size)


# -------------------------------------------------------------------------------------------- knowledge replay
@dataclass(frozen=True)
class Knowledge:
    """What every robot knows at observation ``step`` of a replayed episode.

    Attributes:
        step: observation index t.
        time_s: its recorded time.
        known: (n, H, W) bool cells robot i knows (its own scans and what teammates passed on).
        known_xy: (n, n, 2) float64 where robot i last heard robot j was (NaN: never); row i's own entry is exact.
        rounds: exchange rounds run in the interval ending at this step.
        links: (n, n) bool pairs linked in at least one of those rounds.
    """

    step: int
    time_s: float
    known: np.ndarray
    known_xy: np.ndarray
    rounds: int
    links: np.ndarray


def replay_knowledge(buffer: EpisodeBuffer, episode: Episode, comm: CommConfig, rng: np.random.Generator
                     ) -> Iterator[Knowledge]:
    """Replay the link model on a record; yields one `Knowledge` per observation (T + 1), in order.

    Args:
        comm: range, success probability, outage and round period (``full`` is ignored: always limited).
        rng: the link outcomes' generator (one per view).
    """
    n = buffer.n
    model = CommModel(n, dataclasses.replace(comm, full=False), rng)
    h, w = buffer.map_shapes[episode.map]
    known = np.zeros((n, h, w), dtype=bool)
    known_xy = np.full((n, n, 2), np.nan)
    own = np.arange(n)
    for t in range(len(episode.obs)):
        known |= buffer.scanned(episode, t)
        xy = np.asarray(episode.poses[t], dtype=np.float64)[:, :2]
        known_xy[own, own] = xy
        now = float(episode.time_s[t])
        rounds = 0
        links = np.zeros((n, n), dtype=bool)
        while model.due(now):
            rnd = model.round(model.next_round_s, xy)  # rounds on the period's grid: 0, p, 2p, ...
            rounds += 1
            pairs = rnd.pairs()
            if pairs:
                before = known.copy()
                for i, j in pairs:
                    known[i] |= before[j]
                    known[j] |= before[i]
                    known_xy[i, j] = xy[j]
                    known_xy[j, i] = xy[i]
                links |= rnd.links
        yield Knowledge(t, now, known.copy(), known_xy.copy(), rounds, links)


def robot_view(world: RecordedMap, knowledge: Knowledge, i: int, pose: np.ndarray) -> RobotView:
    """Robot i's `RobotView` from replayed knowledge: its classes, frontiers and what it heard of teammates.

    Path costs and teammates' goals are not replayed (the local observation does not show them): NaN.
    """
    classes = world.classes(knowledge.known[i])
    frontiers = frontiers_of(classes, world.frame)
    n = knowledge.known.shape[0]
    return RobotView(index=i, time_s=knowledge.time_s, pose=np.asarray(pose, dtype=np.float64), classes=classes,
                     frame=world.frame, frontiers=frontiers, path_cost_m=np.full(len(frontiers), np.nan),
                     teammate_xy=knowledge.known_xy[i].copy(), teammate_goal_xy=np.full((n, 2), np.nan),
                     costs_from=_no_costs, first_unbeaten=_no_costs, max_range_m=LidarConfig().max_range_m)


def _no_costs(*args, **kwargs):
    raise NotImplementedError("path costs are not replayed from the records")


def local_views(world: RecordedMap, knowledge: Knowledge, poses: np.ndarray, size: int) -> list[LocalCandidates]:
    """Every robot's local observation and choices from the replayed knowledge (``poses``: (n, 3) at the step),
    built by `candidates_from_view`, as the robots build theirs online."""
    return [candidates_from_view(robot_view(world, knowledge, i, poses[i]), size)
            for i in range(knowledge.known.shape[0])]


def nearest_frontier(local: LocalCandidates, target_xy: np.ndarray) -> int | None:
    """Index into ``local.frontier_xy`` of the centre nearest ``target_xy`` ((2,) world), None without frontiers."""
    return nearest_index(local.frontier_xy, target_xy)


# ----------------------------------------------------------------------------------------------------- teacher
@torch.no_grad()
def teacher_actions(actor: Actor, buffer: EpisodeBuffer, episode: Episode) -> np.ndarray:
    """(T, n) int64 the teacher's most probable pixel per robot at each decision of ``episode``.

    The actor runs in eval mode over the recorded team observations in order, its LSTM state carried from the
    episode's start, as when it acted.
    """
    actor.eval()
    out = []
    hidden = None
    for start in range(0, len(episode), _TEACHER_CHUNK):
        steps = range(start, min(start + _TEACHER_CHUNK, len(episode)))
        obs = torch.from_numpy(np.stack([buffer.unpack_obs(episode.obs[t]) for t in steps]).astype(np.float32))[None]
        scale = torch.tensor([[[episode.scale[t]] for t in steps]], dtype=torch.float32)
        mask = torch.from_numpy(np.stack([buffer.unpack_mask(episode.mask[t]) for t in steps]))[None]
        masked, _, _, hidden = actor(obs, scale, mask, hidden)
        out.append(masked[0].argmax(dim=-1).numpy())
    return np.concatenate(out).astype(np.int64) if out else np.zeros((0, buffer.n), np.int64)


# ------------------------------------------------------------------------------------------------------ chunks
def chunk_name(episode: int, view: int) -> str:
    return f"e{episode:05d}_v{view:03d}.npz"


def view_rng(seed: int, episode: Episode, view: int) -> np.random.Generator:
    """The link outcomes of one view: keyed by the dataset seed, the record's own seed and the view index."""
    return np.random.default_rng(np.random.SeedSequence([seed, episode.seed, view]))


_FIELDS = {"obs": np.uint8, "scale": np.float32, "mask": np.uint8, "label": np.int64, "robot": np.int64,
           "episode": np.int64, "view": np.int64, "step": np.int64, "teacher_action": np.int64,
           "teacher_xy": np.float64, "label_xy": np.float64}
"""Per-sample arrays of a chunk: packed obs (C*S*S bits), scale, packed mask (S*S bits), label a_p^i (flat pixel
of the local observation), robot, episode, view, step, the teacher's a_m^i (flat pixel of the team observation)
and its world point, and the world point of the label's frontier centre."""


def episode_samples(buffer: EpisodeBuffer, episode: Episode, episode_index: int, view: int, actions: np.ndarray,
                    comm: CommConfig, seed: int) -> tuple[dict[str, np.ndarray], int]:
    """One view of one record: the samples (fields of ``_FIELDS``, robot-major, step order) and the count of
    decisions whose rebuilt team observation disagreed with the recorded one in scale or robot pixels."""
    n = buffer.n
    c, size, _ = buffer.obs_shape
    world = recorded_map(episode.map, tuple(buffer.map_shapes[episode.map]))
    rows: list[list[dict]] = [[] for _ in range(n)]
    mismatches = 0
    for know in replay_knowledge(buffer, episode, comm, view_rng(seed, episode, view)):
        t = know.step
        if t >= len(episode):
            break  # the final observation: no decision was made on it
        poses = np.asarray(episode.poses[t], dtype=np.float64)
        glob = global_observation(world, know.known.any(axis=0), poses[:, :2], size)
        recorded = buffer.unpack_obs(episode.obs[t])
        if (not np.isclose(glob.scale_m_per_px, episode.scale[t], rtol=1e-5)
                or not np.array_equal(glob.layers[c - n:], recorded[c - n:])):
            mismatches += 1
        target = glob.world_of(np.array([[a // size, a % size] for a in actions[t]]))
        for i, local in enumerate(local_views(world, know, poses, size)):
            k = nearest_frontier(local, target[i])
            if k is None:
                continue
            label_px = local.obs.frontier_px[k]
            rows[i].append({
                "obs": np.packbits(local.obs.layers), "scale": local.obs.scale_m_per_px,
                "mask": np.packbits(local.mask), "label": int(label_px[0] * size + label_px[1]), "robot": i,
                "episode": episode_index, "view": view, "step": t, "teacher_action": int(actions[t, i]),
                "teacher_xy": target[i], "label_xy": local.frontier_xy[k],
            })
    flat = [r for robot_rows in rows for r in robot_rows]
    empty_shapes = {"obs": (0, (c * size * size + 7) // 8), "mask": (0, (size * size + 7) // 8),
                    "teacher_xy": (0, 2), "label_xy": (0, 2)}
    samples = {k: (np.stack([np.asarray(r[k], dtype=dt) for r in flat]) if flat
                   else np.zeros(empty_shapes.get(k, (0,)), dtype=dt)) for k, dt in _FIELDS.items()}
    return samples, mismatches


def _write_chunk(path: Path, samples: dict[str, np.ndarray], mismatches: int) -> None:
    buf = io.BytesIO()
    np.savez_compressed(buf, geometry_mismatches=np.array(mismatches), **samples)
    atomic_write_bytes(path, buf.getvalue())


# ----------------------------------------------------------------------------------------------------- dataset
@dataclass(frozen=True)
class DatasetInfo:
    """A built dataset.

    Attributes:
        out_dir: its folder (``manifest.json``, ``chunks/``).
        n_robots: team size n (observations have 4 + n layers).
        obs_shape: (4 + n, S, S).
        episodes: records used.
        views_per_record: views per record.
        chunks: chunks in the dataset (episodes * views).
        samples: (robot, step) samples in all.
        written: chunks generated by this call (the others already existed).
        geometry_mismatches: decisions whose rebuilt team observation's scale or robot pixels differed from the
            recorded one (labels there may be off by the difference).
    """

    out_dir: Path
    n_robots: int
    obs_shape: tuple[int, int, int]
    episodes: int
    views_per_record: int
    chunks: int
    samples: int
    written: int
    geometry_mismatches: int


def records_path(records: str | Path) -> Path:
    """The replay file of ``records``: an MR-SAC run folder (its ``replay.npz``) or the file itself."""
    p = Path(records)
    path = p / RECORDS if p.is_dir() else p
    if not path.is_file():
        raise MjexploreError(f"{records}: no records (expected an MR-SAC run folder holding {RECORDS}, or the file)")
    return path


def build_dataset(teacher_ckpt: str | Path, records_dir: str | Path, out_dir: str | Path, views_per_record: int = 4,
                  comm: CommConfig = CommConfig(), seed: int = 0, progress: bool = False) -> DatasetInfo:
    """Generate (or finish) the distillation dataset of ``records_dir`` under ``out_dir``, its views replayed under
    the links of ``comm`` (never ``full``).

    Raises:
        MjexploreError: missing inputs, or ``out_dir`` holds a dataset built with other parameters, teacher or
            records (resuming would mix them).
    """
    if views_per_record < 1:
        raise MjexploreError(f"views_per_record must be >= 1, got {views_per_record}")
    out = Path(out_dir)
    rec_path = records_path(records_dir)
    buffer = EpisodeBuffer.load(rec_path)
    teacher_path = Path(teacher_ckpt)
    actor = load_actor(teacher_path, n_robots=buffer.n)
    if actor.config.n_feature_layers:
        raise MjexploreError(f"{teacher_path}: a teacher with frontier feature layers (trained by DAgger) labels "
                             "no distillation records, which hold no feature layers")
    if comm.full:
        raise MjexploreError("the distillation dataset replays limited links: comm.full must be false")
    params = {
        "views_per_record": views_per_record, "seed": seed, "comm_success": comm.success_prob,
        "comm_range_m": comm.range_m, "outage_s": comm.outage_s, "period_s": comm.period_s,
        "teacher_sha256": sha256_file(teacher_path),
        "records": [[ep.map, ep.seed, len(ep)] for ep in buffer.episodes],
    }
    manifest_path = out / MANIFEST
    if manifest_path.exists():
        old = json.loads(manifest_path.read_text())
        if old.get("format") != DATA_FORMAT or old.get("params") != params:
            changed = sorted(k for k in params if old.get("params", {}).get(k) != params[k])
            raise MjexploreError(f"{out}: holds a dataset built with other {', '.join(changed) or 'format'}; "
                                 "use another folder or delete it")
    chunk_dir = out / CHUNKS
    chunk_dir.mkdir(parents=True, exist_ok=True)
    entries: dict[str, dict] = {}
    written = 0

    def write_manifest(complete: bool) -> None:
        atomic_write_json(manifest_path, {
            "format": DATA_FORMAT, "params": params, "n_robots": buffer.n, "obs_shape": list(buffer.obs_shape),
            "complete": complete, "teacher": str(teacher_path), "records_file": str(rec_path),
            "chunks": entries,
        })

    write_manifest(False)
    from tqdm import tqdm

    jobs = [(k, v) for k in range(len(buffer.episodes)) for v in range(views_per_record)]
    actions_cache: dict[int, np.ndarray] = {}
    for k, v in tqdm(jobs, desc="distill data", unit="view", disable=not progress, leave=False):
        name = chunk_name(k, v)
        path = chunk_dir / name
        ep = buffer.episodes[k]
        if path.exists():
            with np.load(path, allow_pickle=False) as z:
                entries[name] = {"episode": k, "view": v, "map": ep.map, "samples": int(z["label"].shape[0]),
                                 "geometry_mismatches": int(z["geometry_mismatches"])}
            continue
        if k not in actions_cache:
            actions_cache.clear()
            actions_cache[k] = teacher_actions(actor, buffer, ep)
        samples, mismatches = episode_samples(buffer, ep, k, v, actions_cache[k], comm, seed)
        _write_chunk(path, samples, mismatches)
        written += 1
        entries[name] = {"episode": k, "view": v, "map": ep.map, "samples": int(samples["label"].shape[0]),
                         "geometry_mismatches": mismatches}
        write_manifest(False)
    write_manifest(True)
    return DatasetInfo(out, buffer.n, tuple(buffer.obs_shape), len(buffer.episodes), views_per_record, len(entries),
                       sum(e["samples"] for e in entries.values()), written,
                       sum(e["geometry_mismatches"] for e in entries.values()))


class DistillDataset:
    """All samples of a built dataset in memory (bit-packed), with their sequences.

    Attributes (N samples): ``obs`` (N, P) uint8 packed layers, ``scale`` (N,) float32, ``mask`` (N, Q) uint8 packed,
    ``label``, ``robot``, ``episode``, ``view``, ``step`` (N,) int64, plus the teacher's pixel and points.
    """

    def __init__(self, arrays: dict[str, np.ndarray], n_robots: int, obs_shape: tuple[int, int, int]):
        self.arrays = arrays
        self.n_robots = n_robots
        self.obs_shape = tuple(obs_shape)
        for k, v in arrays.items():
            setattr(self, k, v)

    @classmethod
    def load(cls, dataset_dir: str | Path) -> "DistillDataset":
        d = Path(dataset_dir)
        manifest_path = d / MANIFEST
        if not manifest_path.is_file():
            raise MjexploreError(f"{d}: no distillation dataset ({MANIFEST} missing); build it first")
        manifest = json.loads(manifest_path.read_text())
        if manifest.get("format") != DATA_FORMAT:
            raise MjexploreError(f"{manifest_path}: not a distillation dataset (format {manifest.get('format')!r})")
        if not manifest.get("complete"):
            raise MjexploreError(f"{d}: dataset generation did not finish; rerun it to complete it")
        parts: dict[str, list[np.ndarray]] = {k: [] for k in _FIELDS}
        for name in sorted(manifest["chunks"]):
            with np.load(d / CHUNKS / name, allow_pickle=False) as z:
                for k in _FIELDS:
                    parts[k].append(z[k])
        arrays = {k: (np.concatenate(v) if v else np.zeros(0, _FIELDS[k])) for k, v in parts.items()}
        return cls(arrays, int(manifest["n_robots"]), tuple(manifest["obs_shape"]))

    def __len__(self) -> int:
        return int(self.arrays["label"].shape[0])

    def sequences(self, robot: int) -> list[np.ndarray]:
        """Sample indices of each (episode, view) sequence of ``robot``, each in step order."""
        idx = np.flatnonzero(self.arrays["robot"] == robot)
        if idx.size == 0:
            return []
        key = self.arrays["episode"][idx] * 100_000 + self.arrays["view"][idx]
        cuts = np.flatnonzero(np.diff(key)) + 1
        return [s for s in np.split(idx, cuts)]

    def observations(self, idx: np.ndarray) -> np.ndarray:
        """(K, C, S, S) uint8 layers of samples ``idx``."""
        size = int(np.prod(self.obs_shape))
        packed = self.arrays["obs"][np.asarray(idx)]
        return np.unpackbits(packed, axis=1, count=size).reshape(len(packed), *self.obs_shape)

    def masks(self, idx: np.ndarray) -> np.ndarray:
        """(K, S*S) bool action masks of samples ``idx``."""
        a = self.obs_shape[1] * self.obs_shape[2]
        return np.unpackbits(self.arrays["mask"][np.asarray(idx)], axis=1, count=a).astype(bool)
