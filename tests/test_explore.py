"""Team exploration end to end: selectors, comm model, metrics, determinism, videos."""

import json

import cv2
import numpy as np
import pytest

from mjexplore.cli import main
from mjexplore.comm import CommConfig, CommModel
from mjexplore.errors import MjexploreError
from mjexplore.explore import Exploration, ExploreConfig, explore, overlap_metrics
from mjexplore.maps.catalog import resolve_map
from mjexplore.selectors import make_selector, planner_names
from mjexplore.world import build_world

TIME_BOUND_S = 120.0


def run(planner, robots=3, seed=1, comm=CommConfig(), map_name="tiny/four_rooms", time_limit_s=TIME_BOUND_S):
    world = build_world(resolve_map(map_name), robots, seed=seed)
    exp = Exploration(world, make_selector(planner), ExploreConfig(time_limit_s=time_limit_s, comm=comm), seed=seed)
    return exp, explore(exp)


@pytest.mark.parametrize("planner", ["nearest", "infogain", "minpos", "random"])
@pytest.mark.parametrize("robots", [2, 3])
def test_every_selector_explores_a_tiny_map(planner, robots):
    exp, m = run(planner, robots=robots, seed=2)
    assert m["completed"] and m["termination_reason"] == "coverage"
    assert m["coverage"] >= 0.99
    assert m["sim_time_s"] < TIME_BOUND_S
    assert m["curve"]["coverage"][0] < 0.6  # the start did not already show everything
    assert m["decisions"] >= 2 and sum(m["distance_m"]) > 1.0
    assert m["collisions"] <= 2


def test_metrics_contract_and_monotone_curve():
    _, m = run("minpos", seed=3)
    for key in ("completed", "termination_reason", "coverage", "sim_time_s", "time_to_coverage_s", "distance_m",
                "overlap", "decisions", "collisions", "comm_messages", "comm_bytes", "wall_time_s",
                "real_time_factor", "config", "seed", "curve"):
        assert key in m, key
    assert set(m["time_to_coverage_s"]) == {"0.8", "0.9", "0.95", "0.99"}
    marks = [m["time_to_coverage_s"][k] for k in ("0.8", "0.9", "0.95", "0.99")]
    assert all(t is not None for t in marks) and marks == sorted(marks)
    cov = np.array(m["curve"]["coverage"])
    area = np.array(m["curve"]["explored_m2"])
    assert np.all(np.diff(m["curve"]["t_s"]) > 0)
    assert np.all(np.diff(cov) >= -1e-9) and np.all(np.diff(area) >= -1e-9)  # knowledge only grows
    assert len(m["distance_m"]) == 3 and m["comm_messages"] > 0 and m["comm_bytes"] > m["comm_messages"]
    assert m["config"]["comm"]["range_m"] == 30.0
    split = m["time_split_s"]  # the stages the benchmark prints, physics and LiDAR apart
    assert set(split) == {"physics", "lidar", "mapping", "comm", "frontiers", "planning", "control"}
    assert all(v > 0 for v in split.values()) and sum(split.values()) <= m["wall_time_s"]
    json.dumps(m)  # serialisable as is


def test_same_seed_same_metrics():
    drop = ("wall_time_s", "real_time_factor", "time_split_s")
    a = {k: v for k, v in run("infogain", seed=4)[1].items() if k not in drop}
    b = {k: v for k, v in run("infogain", seed=4)[1].items() if k not in drop}
    assert a == b


def test_comm_link_statistics_match_the_settings():
    cfg = CommConfig(success_prob=0.7, outage_s=5.0, period_s=1.0, range_m=30.0)
    comm = CommModel(4, cfg, np.random.default_rng(0))
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [100.0, 0.0]])
    rounds = [comm.round(float(t), pos) for t in range(20_000)]
    assert comm.failures / comm.attempts == pytest.approx(0.3, abs=0.01)
    # After a failure at t a robot stays silent for exactly the outage: its next attempt is at t + 5.
    att = np.array([r.attempted[0] for r in rounds])
    ok = np.array([r.succeeded[0] for r in rounds])
    fails = np.flatnonzero(att & ~ok)
    for t in fails[:200]:
        assert not att[t + 1 : t + 5].any() and att[t + 5]
    links = np.array([r.links for r in rounds])
    assert not links[:, 0, 3].any()  # 100 m apart: out of range
    both02 = np.array([r.succeeded[0] and r.succeeded[2] for r in rounds])
    assert np.array_equal(links[:, 0, 2], both02)  # 20 m: in range, linked whenever both succeed
    both = np.array([r.succeeded[0] and r.succeeded[1] for r in rounds])
    assert np.array_equal(links[:, 0, 1], both) and np.array_equal(links[:, 0, 1], links[:, 1, 0])
    full = CommModel(4, CommConfig(full=True), np.random.default_rng(0)).round(0.0, pos)
    assert full.links.sum() == 12  # every ordered pair, distance notwithstanding


def test_no_communication_means_no_shared_maps():
    exp, m = run("nearest", seed=5, comm=CommConfig(success_prob=0.0))
    assert m["comm_messages"] == 0 and m["comm_bytes"] == 0
    assert np.isnan(exp.known_xy[0, 1]).all()  # robot 0 never heard of robot 1


def test_overlap_definitions_on_a_hand_made_case():
    bits = np.zeros((2, 5), np.uint8)
    bits[0, :4] |= 1  # robot 0 saw 4 cells
    bits[0, 2:] |= 2  # robot 1 saw 3 cells, 2 of them shared
    bits[1, 0] = 1 | 2 | 4  # one cell seen by three robots
    out = overlap_metrics(bits)
    # union 6 cells; sum of areas 4 + 3 + 3 (the triple cell) = 10 -> 10/6 - 1; multi-seen 3/6.
    assert out["sum_minus_one"] == pytest.approx(10 / 6 - 1, abs=1e-5)
    assert out["multi_seen"] == pytest.approx(0.5)
    assert overlap_metrics(np.zeros((3, 3), np.uint8)) == {"sum_minus_one": 0.0, "multi_seen": 0.0}


def test_unknown_planner_lists_the_valid_ones(capsys):
    with pytest.raises(MjexploreError, match="valid planners: " + ", ".join(planner_names())):
        make_selector("greedy")
    assert main(["explore", "tiny/four_rooms", "--planner", "greedy", "--out", "/tmp/never"]) == 2
    assert "nearest" in capsys.readouterr().err


def test_explore_cli_writes_metrics_video_and_picture(tmp_path, capsys):
    video = tmp_path / "run.mp4"
    code = main(["explore", "tiny/four_rooms", "--robots", "2", "--planner", "nearest", "--comm-success", "0.8",
                 "--seed", "2", "--out", str(tmp_path), "--video", str(video), "--frame-period", "1.0",
                 "--frame-size", "128", "--time-limit", "120"])
    assert code == 0, capsys.readouterr().err
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["completed"] and m["seed"] == 2 and m["config"]["comm"]["success_prob"] == 0.8
    cap = cv2.VideoCapture(str(video))
    frames = 0
    while cap.read()[0]:
        frames += 1
    # A frame at t = 0, one per simulated second, and the final state.
    assert frames == int(np.floor(m["sim_time_s"] / 1.0)) + 2
    assert cv2.imread(str(tmp_path / "final.png")).shape[:2] == (128, 256)


def test_explore_cli_applies_lidar_noise_and_still_completes(tmp_path, capsys):
    code = main(["explore", "tiny/offices", "--robots", "2", "--planner", "nearest", "--seed", "0", "--out",
                 str(tmp_path), "--time-limit", "120", "--lidar-noise-range-sigma-m", "0.05",
                 "--lidar-noise-dropout-prob", "0.2"])
    assert code == 0, capsys.readouterr().err
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["config"]["sim"]["lidar_noise"]["range_sigma_m"] == 0.05
    assert m["config"]["sim"]["lidar_noise"]["dropout_prob"] == 0.2
    assert m["completed"], m["termination_reason"]  # 5 cm of noise and 20 % dropout do not keep the map from closing


@pytest.mark.parametrize("planner", ["nearest", "minpos"])
def test_maps_with_odd_sides_are_explored(planner):
    """Frontier ranking works on a 2x coarser costmap; a map side that is odd in occupancy cells must not
    break it (tiny/two_rooms at 0.25 m per map cell is 7 x 12 occupancy cells)."""
    world = build_world(resolve_map("tiny/two_rooms", cell_size_m=0.25), 1, seed=0)
    exp = Exploration(world, make_selector(planner), ExploreConfig(time_limit_s=20.0), seed=0)
    assert exp.frame.shape[0] % 2 == 1
    m = explore(exp)
    assert m["termination_reason"] != "physics_error" and m["coverage"] > 0.5


def _bfs4(traversable: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Textbook breadth-first fill over 4-neighbours, the reference for `reachable_from`."""
    out = np.zeros(traversable.shape, dtype=bool)
    if not traversable[start]:
        return out
    queue, out[start] = [start], True
    while queue:
        r, c = queue.pop()
        for nr, nc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if 0 <= nr < traversable.shape[0] and 0 <= nc < traversable.shape[1] and traversable[nr, nc] \
                    and not out[nr, nc]:
                out[nr, nc] = True
                queue.append((nr, nc))
    return out


def test_reachable_from_is_the_start_cells_4_connected_component():
    """Against a breadth-first fill on random grids (edges included); a lethal start reaches nothing."""
    from mjexplore.explore import reachable_from
    from mjexplore.maps.grid import GridMap
    from mjexplore.planning import Costmap

    rng = np.random.default_rng(3)
    starts_lethal = 0
    for _ in range(60):
        h, w = (int(v) for v in rng.integers(1, 40, size=2))
        trav = rng.random((h, w)) < rng.uniform(0.3, 0.9)
        cm = Costmap(traversable=trav, cost=np.where(trav, 0.0, np.inf).astype(np.float32),
                     frame=GridMap(np.zeros((h, w), dtype=bool), 0.25))
        start = (int(rng.integers(h)), int(rng.integers(w)))
        starts_lethal += not trav[start]
        np.testing.assert_array_equal(reachable_from(cm, start), _bfs4(trav, start))
    assert starts_lethal > 0
    assert not reachable_from(cm, None).any()
