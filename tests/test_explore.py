"""Team exploration end to end: selectors, comm model, metrics, determinism, videos."""

import json

import cv2
import numpy as np
import pytest

from mjexplore.app.cli import main
from mjexplore.mission.comm import CommConfig, CommModel
from mjexplore.errors import MjexploreError
from mjexplore.mission.metrics import mission_metrics, overlap_metrics
from mjexplore.mission.runner import Exploration, ExploreConfig, explore
from mjexplore.maps.catalog import resolve_map
from mjexplore.policies.registry import make_selector, planner_names
from mjexplore.world.builder import build_world

TIME_BOUND_S = 120.0


def run(planner, robots=3, seed=1, comm=CommConfig(), map_name="tiny/four_rooms", time_limit_s=TIME_BOUND_S):
    world = build_world(resolve_map(map_name), robots, seed=seed)
    exp = Exploration(world, make_selector(planner), ExploreConfig(time_limit_s=time_limit_s, comm=comm), seed=seed)
    return exp, explore(exp)


@pytest.mark.parametrize("planner", ["nearest", "infogain", "minpos", "random", "infogain:1,2,2,2", "adaptive:1.0"])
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
                "real_time_factor", "config", "seed", "curve", "idle_time_s", "stuck_time_s", "time_limit_s",
                "free_area_m2", "unreachable_free_m2"):
        assert key in m, key
    assert len(m["idle_time_s"]) == len(m["stuck_time_s"]) == 3
    assert all(0 <= a + b <= m["sim_time_s"] for a, b in zip(m["idle_time_s"], m["stuck_time_s"]))
    assert m["time_limit_s"] == TIME_BOUND_S and m["unreachable_free_m2"] == 0.0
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


def test_metrics_of_a_mission_not_yet_run_say_running_and_time_the_first_scans():
    world = build_world(resolve_map("tiny/four_rooms"), 2, seed=1)
    exp = Exploration(world, make_selector("nearest"), ExploreConfig(time_limit_s=TIME_BOUND_S), seed=1)
    m = mission_metrics(exp)
    assert m["termination_reason"] == "running" and not m["completed"] and m["decisions"] == 0
    assert 0 < m["coverage"] == m["curve"]["coverage"][-1] < 1  # the start's scans, integrated by reset
    assert set(m["time_split_s"]) == set(exp.watch.totals)
    split = exp.watch.totals  # unrounded: reset's stages take a few milliseconds
    assert split["mapping"] > 0 and split["comm"] > 0 and split["planning"] == split["control"] == 0.0
    assert exp.watch.elapsed_s() >= sum(split.values())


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
    from mjexplore.planning.reach import reachable_from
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


def test_no_frontier_left_below_the_coverage_goal_is_not_completed():
    """Frontiers too small to count leave nothing to explore at the start: the mission ends, not completed."""
    world = build_world(resolve_map("tiny/four_rooms"), 2, seed=1)
    exp = Exploration(world, make_selector("nearest"), ExploreConfig(time_limit_s=60.0, frontier_min_size_cells=10**6),
                      seed=1)
    m = explore(exp)
    assert m["termination_reason"] == "no_frontiers" and m["coverage"] < 0.99
    assert not m["completed"]


SEALED_AND_NARROW = "\n".join(
    ["#" * 36]
    + ["#" + "." * 16 + ("." if r == 8 else "#") + "." * 8 + "#" + ("." * 8 + "#" if r <= 8 else "#" * 9)
       for r in range(1, 17)]
    + ["#" * 36])
"""0.25 m cells: room A (4 x 4 m, the start), room B behind a one-cell (0.25 m) gap in A's east wall that no
robot fits through, and room C (2 x 2 m) sealed off."""


def test_space_the_robots_cannot_enter_is_counted_apart_and_the_mission_completes():
    from mjexplore.maps.loaders import parse_ascii
    from mjexplore.world.spawn import Pose2D

    grid = parse_ascii(SEALED_AND_NARROW, name="sealed_and_narrow", cell_size_m=0.25)
    room_a, room_b, room_c = 16 * 16 * 0.0625, 8 * 16 * 0.0625, 8 * 8 * 0.0625
    assert grid.free_area_m2 == pytest.approx(room_a + room_b + room_c + 0.0625)  # the gap cell
    x0, y0 = grid.cell_to_world(8, 8)
    world = build_world(grid, 1, poses=[Pose2D(float(x0), float(y0), 0.0)])
    exp = Exploration(world, make_selector("nearest"), ExploreConfig(time_limit_s=120.0), seed=0)
    m = explore(exp)
    # A, plus the gap and the first cells behind it that a robot in the doorway would touch.
    assert room_a <= m["free_area_m2"] <= room_a + 1.0
    assert m["unreachable_free_m2"] == pytest.approx(grid.free_area_m2 - m["free_area_m2"], abs=1e-3)
    assert m["completed"] and m["termination_reason"] == "coverage", m["termination_reason"]


def test_the_default_time_limit_grows_with_the_free_area_and_is_recorded():
    from mjexplore.mission.runner import TIME_LIMIT_FLOOR_S, auto_time_limit_s

    assert ExploreConfig().time_limit_s is None
    assert auto_time_limit_s(100.0, 3) == TIME_LIMIT_FLOOR_S  # small maps keep the floor
    assert auto_time_limit_s(7461.0, 4) == pytest.approx(7461.0)  # 2 s/m² over sqrt(4)
    assert auto_time_limit_s(7461.0, 4) < auto_time_limit_s(7461.0, 3)
    world = build_world(resolve_map("room-64-64-8"), 3, seed=0)
    exp = Exploration(world, make_selector("nearest"), ExploreConfig(), seed=0)
    assert exp.time_limit_s == pytest.approx(auto_time_limit_s(3232.0, 3)) and exp.time_limit_s > 3000
    assert exp.metrics()["time_limit_s"] == round(exp.time_limit_s, 3)
    assert Exploration(world, make_selector("nearest"), ExploreConfig(time_limit_s=50.0), seed=0).time_limit_s == 50.0
    with pytest.raises(ValueError, match="time limit"):
        ExploreConfig(time_limit_s=float("inf"))


def test_explore_cli_time_limit_defaults_to_auto(tmp_path, capsys):
    code = main(["explore", "tiny/corridor", "--robots", "1", "--seed", "0", "--out", str(tmp_path)])
    assert code == 0, capsys.readouterr().err
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["config"]["time_limit_s"] is None and m["time_limit_s"] == 900.0
    assert main(["explore", "tiny/corridor", "--time-limit", "nan", "--out", str(tmp_path)]) == 2
    assert "--time-limit" in capsys.readouterr().err


@pytest.mark.parametrize("backend", ["physics", "kinematic"])
def test_idle_and_stuck_time_are_counted_on_every_backend(backend):
    """Three robots in two small rooms get in each other's way; told to stay, they idle until they re-decide."""
    world = build_world(resolve_map("tiny/two_rooms"), 3, seed=1)
    config = ExploreConfig(time_limit_s=60.0, backend=backend)
    m = explore(Exploration(world, make_selector("nearest"), config, seed=1))
    assert m["completed"] and max(m["stuck_time_s"]) > 0
    assert all(0 <= a + b <= m["sim_time_s"] + 1e-6 for a, b in zip(m["idle_time_s"], m["stuck_time_s"]))
    exp = Exploration(world, make_selector("nearest"), config, seed=1)
    exp.apply_goals([None, None, None])
    report = exp.run_until_decision()
    assert report.triggers == ["r0:idle", "r1:idle", "r2:idle"]
    np.testing.assert_allclose(exp.activity.idle_s, report.duration_s)
    assert not exp.activity.stuck_s.any()

def test_a_robot_whose_every_frontier_is_claimed_shares_one_rather_than_stand():
    """Claims spread the team while some frontier is open; a robot that heard a teammate's goal at every
    frontier it can reach (maybe long ago: a claim lasts until the next link) goes anyway: standing left
    robots idle most of a mission under lossy links."""
    world = build_world(resolve_map("tiny/two_rooms"), 3, seed=1)
    exp = Exploration(world, make_selector("nearest"), ExploreConfig(time_limit_s=60.0), seed=1)
    selector = exp.selector
    centres = [f.centre_xy for f in exp.view(2).frontiers]
    assert len(centres) == 2
    exp.known_goal[2, 0] = centres[0]  # one of them claimed: the claim stands, the other frontier is taken
    view = exp.view(2)
    assert np.isfinite(view.teammate_goal_xy[0]).all()
    assert selector.choose(view).xy == pytest.approx(centres[1])
    exp.known_goal[2, 1] = centres[1]  # both claimed: no claim is shown, the nearest frontier is taken
    view = exp.view(2)
    assert np.isnan(view.teammate_goal_xy).all()
    goal = selector.choose(view)
    assert goal is not None and goal.xy == pytest.approx(centres[int(np.argmin(view.path_cost_m))])


def test_a_mission_out_of_frontiers_whose_last_scans_met_the_goal_ends_completed():
    """Coverage is checked every goal_check_period_s; a mission told to stop for want of frontiers first
    looks at it (with the checks made rare here, the coverage reached meanwhile is unseen until then)."""
    world = build_world(resolve_map("tiny/four_rooms"), 2, seed=2)
    exp = Exploration(world, make_selector("nearest"), ExploreConfig(
        time_limit_s=60.0, coverage_goal=0.7, goal_check_period_s=1000.0, curve_period_s=1000.0), seed=2)
    while exp.sim.time_s < 10.0:
        if exp.needs_decision:
            exp.decide()
        exp.run_until_decision()
    assert not exp.done and exp._team_coverage()[0] >= 0.7
    exp.finish("no_frontiers")
    m = exp.metrics()
    assert m["termination_reason"] == "coverage" and m["completed"]
