"""The motion model of the physics robot: timetable properties, the packaged fit, the fit command, held-out physics."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest

from mjexplore.app.cli import main
from mjexplore.errors import MjexploreError
from mjexplore.maps.catalog import resolve_map
from mjexplore.sim.motion import (FITTED_FIELDS, MODEL_FILE, MotionModel, arc_at_time, pose_at, speed_scales,
                                  time_at_arc, timetable)
from mjexplore.app.motion_fit import Trial, collect, errors, fit, known_map, pass_times
from mjexplore.navigation.navigator import NavigatorConfig, _speed_scale_at
from mjexplore.planning.costmap import costmap_of

MODEL = MotionModel(cruise_speed_mps=0.8, turn_rate_radps=2.0, start_s=0.1, heading_rate_per_s=1.5,
                    arc_s_per_rad2=0.08)
STEP = 0.25


def straight(length_m: float) -> np.ndarray:
    n = int(round(length_m / STEP))
    return np.column_stack([np.arange(n + 1) * STEP, np.zeros(n + 1)])


def grid_walk(rng: np.random.Generator, n: int) -> np.ndarray:
    """An 8-connected walk of ``n`` steps on a 0.25 m grid that keeps going roughly one way, like an A* path."""
    moves = np.array([(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1)])
    k, steps = 0, []
    for _ in range(n):
        k = (k + rng.choice([-1, 0, 0, 0, 1])) % 8
        steps.append(moves[k])
    return np.vstack([[0, 0], np.cumsum(steps, axis=0)]) * STEP


def dwells(table) -> np.ndarray:
    """Time spent turning in place at each knot pair that does not move along the path."""
    still = np.diff(table.knot_arc_m) == 0
    return np.diff(table.knot_time_s)[still]


def test_straight_path_costs_length_over_cruise_plus_start_and_goal_slowdown():
    m, length = MODEL, 10.0
    expected = m.start_s + (length - m.slow_down_m + m.slow_down_m * math.log(m.slow_down_m / m.goal_tolerance_m)) \
        / m.cruise_speed_mps
    table = timetable(straight(length), 0.0, m)
    assert table.total_s == pytest.approx(expected, rel=1e-12)
    assert table.final_arc_m == pytest.approx(length - m.goal_tolerance_m)
    assert table.final_yaw_rad == 0.0 and not dwells(table).any()
    # Before the slow-down zone every 0.25 m step costs the same; half the clearance factor, twice the time.
    assert np.allclose(np.diff(table.vertex_time_s[1:30]), STEP / m.cruise_speed_mps)
    slow = timetable(straight(length), 0.0, m, speed_scale=np.full(41, 0.5))
    assert slow.total_s - m.start_s == pytest.approx(2 * (expected - m.start_s))
    assert timetable(straight(length), 0.0, m, from_rest=False).total_s == pytest.approx(expected - m.start_s)


@pytest.mark.parametrize("seed", range(8))
def test_times_and_arcs_never_go_back(seed):
    rng = np.random.default_rng(seed)
    path = grid_walk(rng, int(rng.integers(2, 200)))
    table = timetable(path, rng.uniform(-np.pi, np.pi), MODEL, speed_scale=rng.uniform(0.4, 1.0, len(path)))
    for values in (table.vertex_time_s, table.knot_time_s, table.knot_arc_m, table.arc_m):
        assert np.all(np.diff(values) >= 0)
    assert table.vertex_time_s[0] == 0.0 and table.vertex_time_s[-1] == table.total_s > 0
    assert np.all(np.abs(np.diff(table.knot_yaw_rad)) <= np.pi + 1e-9)


def test_a_start_facing_away_turns_in_place_first():
    m = MODEL
    ahead, behind = timetable(straight(5.0), 0.0, m), timetable(straight(5.0), np.pi, m)
    assert dwells(behind)[0] == pytest.approx((np.pi - m.turn_in_place_rad) / m.turn_rate_radps)
    assert behind.total_s - ahead.total_s >= dwells(behind)[0]
    assert behind.final_yaw_rad == pytest.approx(0.0, abs=1e-3)


def test_a_u_turn_costs_the_turn_in_place():
    m = MODEL
    out = straight(5.0)
    back = np.column_stack([out[-2::-1, 0], np.full(len(out) - 1, STEP)])  # one cell over, the way it came
    u_turn = np.vstack([out, back])
    line = straight(timetable(u_turn, 0.0, m).arc_m[-1])
    u, flat = timetable(u_turn, 0.0, m), timetable(line, 0.0, m)
    assert dwells(u).sum() * m.turn_rate_radps >= np.pi - 2 * m.turn_in_place_rad  # radians turned in place
    assert u.total_s - flat.total_s >= (np.pi - 2 * m.turn_in_place_rad) / m.turn_rate_radps
    assert abs(u.final_yaw_rad) == pytest.approx(np.pi, abs=0.05)


def test_a_path_within_the_goal_tolerance_is_reached_at_once():
    table = timetable(np.array([[0.0, 0.0], [0.25, 0.0]]), 1.0, MODEL)
    assert table.total_s == 0.0 and list(table.vertex_time_s) == [0.0, 0.0]
    assert np.allclose(pose_at(np.array([[0.0, 0.0], [0.25, 0.0]]), table, 3.0), [0.0, 0.0, 1.0])
    assert timetable(np.array([[2.0, 3.0]]), 0.0, MODEL).total_s == 0.0


@pytest.mark.parametrize("seed", range(4))
def test_pose_at_the_vertex_times_is_the_vertices(seed):
    rng = np.random.default_rng(seed)
    path = grid_walk(rng, 120)
    table = timetable(path, rng.uniform(-np.pi, np.pi), MODEL)
    passed = table.arc_m < table.final_arc_m
    poses = pose_at(path, table, table.vertex_time_s[passed])
    assert np.allclose(poses[:, :2], path[passed], atol=1e-9)
    arrivals = np.searchsorted(table.knot_arc_m, table.arc_m[passed])  # first knot of each vertex: its arrival
    yaw = table.knot_yaw_rad[arrivals]
    assert np.allclose(np.angle(np.exp(1j * (poses[:, 2] - yaw))), 0.0, atol=1e-9)
    end = pose_at(path, table, table.total_s + 100.0)
    assert np.hypot(*(end[:2] - pose_at(path, table, table.total_s)[:2])) < 1e-12
    assert pose_at(path, table, -1.0)[:2].tolist() == path[0].tolist()


@pytest.mark.parametrize("seed", range(4))
def test_time_at_arc_inverts_arc_at_time(seed):
    rng = np.random.default_rng(seed)
    path = grid_walk(rng, 80)
    table = timetable(path, rng.uniform(-np.pi, np.pi), MODEL)
    for s in rng.uniform(0, table.final_arc_m, 50):
        assert arc_at_time(table, time_at_arc(table, s)) == pytest.approx(s, abs=1e-9)
    moving = [t for t in rng.uniform(0, table.total_s, 50) if not _turning(table, t)]
    for t in moving:
        assert time_at_arc(table, arc_at_time(table, t)) == pytest.approx(t, abs=1e-9)
    assert time_at_arc(table, table.arc_m[-1] + 5.0) == table.total_s


def _turning(table, t: float) -> bool:
    i = np.searchsorted(table.knot_time_s, t, side="right") - 1
    return i + 1 < len(table.knot_arc_m) and table.knot_arc_m[i] == table.knot_arc_m[i + 1]


def test_bad_paths_are_refused():
    with pytest.raises(ValueError, match="shape"):
        timetable(np.zeros((3, 3)), 0.0, MODEL)
    with pytest.raises(ValueError, match="speed_scale"):
        timetable(straight(2.0), 0.0, MODEL, speed_scale=np.ones(3))
    with pytest.raises(ValueError, match="finite"):
        timetable(np.array([[0.0, 0.0], [1.0, np.nan]]), 0.0, MODEL)
    with pytest.raises(ValueError, match="finite"):
        timetable(straight(2.0), np.inf, MODEL)


def test_speed_scales_are_the_navigators():
    grid = resolve_map("tiny/four_rooms")
    config = NavigatorConfig().costmap
    costmap = costmap_of(known_map(grid), config)
    cells = np.argwhere(np.ones(costmap.shape, dtype=bool))
    f = costmap.frame
    xs, ys = f.cell_to_world(cells[:, 0], cells[:, 1])
    ours = speed_scales(costmap, cells, config.clearance_cost_weight)
    theirs = [_speed_scale_at(costmap.cost, float(f.origin_xy_m[0]), float(f.origin_xy_m[1]), float(f.cell_size_m),
                              float(x), float(y), max(config.clearance_cost_weight, 1e-9)) for x, y in zip(xs, ys)]
    assert np.allclose(ours, theirs) and ours.min() == pytest.approx(0.4) and ours.max() == 1.0


def test_the_packaged_model_is_the_default_and_records_its_fit():
    doc = json.loads(MODEL_FILE.read_text())
    assert MotionModel.default() == MotionModel(**doc["model"]) == MotionModel.from_json(MODEL_FILE)
    fit_doc = doc["fit"]
    assert fit_doc["n_trials"] >= 500 and fit_doc["failed_trials"] == 0 and fit_doc["rms_rel_error"] < 0.03
    assert set(fit_doc["per_map"]) == set(fit_doc["maps"]) and fit_doc["fitted_fields"] == list(FITTED_FIELDS)
    assert timetable(straight(3.0), 0.0).total_s == timetable(straight(3.0), 0.0, MotionModel.default()).total_s


@pytest.mark.parametrize("text, needle", [
    ("{", "motion.json:1: not JSON"),
    ('{"fit": {}}', 'no "model" object'),
    ('{"model": {"cruise_speed": 1}}', "unknown motion model field(s) cruise_speed"),
    ('{"model": {"cruise_speed_mps": -1}}', "MotionModel.cruise_speed_mps must be"),
])
def test_a_bad_model_file_is_one_clear_error(tmp_path, text, needle):
    path = tmp_path / "motion.json"
    path.write_text(text)
    with pytest.raises(MjexploreError, match="^" + re.escape(str(tmp_path))) as exc:
        MotionModel.from_json(path)
    assert needle in str(exc.value)


def test_pass_times_follow_the_projection():
    path = straight(2.0)
    trace = np.column_stack([np.arange(0, 2.05, 0.1), np.full(21, 0.05)])  # 1 m/s, beside the path, 0.1 s samples
    assert np.allclose(pass_times(path, trace, 0.1), path[:, 0])
    stopped = pass_times(path, trace[:11], 0.1)  # stopped after 1 m
    assert np.allclose(stopped[:5], path[:5, 0]) and np.isnan(stopped[5:]).all()
    # A path that comes back one cell over: the way back is passed when driven, not when first near it.
    u_turn = np.vstack([path, path[::-1] + [0.0, STEP]])
    trace = np.vstack([path, path[::-1] + [0.0, STEP]])
    times = pass_times(u_turn, trace, 1.0)
    assert np.allclose(times, np.arange(len(u_turn)), atol=1e-9)


def test_the_fit_recovers_a_known_model():
    rng = np.random.default_rng(3)
    truth = dataclasses.replace(MODEL, cruise_speed_mps=0.7, turn_rate_radps=1.6, start_s=0.15, heading_rate_per_s=1.2,
                                arc_s_per_rad2=0.12)
    trials = []
    for _ in range(30):
        path = grid_walk(rng, int(rng.integers(20, 120)))
        yaw, scale = rng.uniform(-np.pi, np.pi), rng.uniform(0.4, 1.0, len(path))
        table = timetable(path, yaw, truth, scale)
        seen = np.where(table.arc_m < table.final_arc_m, table.vertex_time_s, np.nan)
        trials.append(Trial("walk", path, scale, yaw, seen, table.total_s, "reached"))
    fitted = fit(trials, MODEL)
    for name in FITTED_FIELDS:
        assert getattr(fitted, name) == pytest.approx(getattr(truth, name), rel=2e-3, abs=2e-3), name
    assert errors(trials, fitted)["rms_rel_error"] < 1e-4


def test_fit_motion_writes_a_model_file(tmp_path, capsys):
    out = tmp_path / "model.json"
    assert main(["fit-motion", "--maps", "tiny/four_rooms", "--trials", "2", "--seed", "5", "--out", str(out)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["out"] == str(out) and summary["n_trials"] == 2 and summary["failed_trials"] == 0
    doc = json.loads(out.read_text())
    assert doc["fit"]["maps"] == ["tiny/four_rooms"] and doc["fit"]["seed"] == 5
    assert MotionModel.from_json(out).cruise_speed_mps == summary["cruise_speed_mps"]
    first = out.read_bytes()
    assert main(["fit-motion", "--maps", "tiny/four_rooms", "--trials", "2", "--seed", "5", "--out", str(out)]) == 0
    assert out.read_bytes() == first  # one seed, one file


def test_fit_motion_prints_its_help(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["fit-motion", "--help"])
    assert exc.value.code == 0 and "--trials N" in capsys.readouterr().out


@pytest.mark.parametrize("argv, needle", [
    (["--trials", "0"], "--trials must be an integer >= 1, got 0"),
    (["--maps", "nowhere"], "nowhere: no such map"),
    (["--seed", "-1"], "--seed must be an integer >= 0"),
    (["--maps", "{cell}", "--trials", "1"], "cell.txt: found no two connected traversable cells 1 m apart"),
])
def test_fit_motion_bad_input_is_one_line(tmp_path, capsys, argv, needle):
    (tmp_path / "cell.txt").write_text("###\n#.#\n###\n")  # one free cell: nowhere to drive
    argv = [a.format(cell=tmp_path / "cell.txt") for a in argv]
    assert main(["fit-motion", "--out", str(tmp_path / "m.json"), *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and not (tmp_path / "m.json").exists()


def test_the_packaged_model_predicts_physics_on_maps_it_was_not_fitted_on():
    trials = collect(["maze:7", "tiny/four_rooms"], 6, seed=11)
    assert not set(t.map_name for t in trials) & set(json.loads(MODEL_FILE.read_text())["fit"]["maps"])
    assert all(t.reason == "reached" for t in trials)
    model = MotionModel.default()
    for t in trials:
        predicted = timetable(t.path_xy, t.start_yaw_rad, model, t.speed_scale).total_s
        assert abs(predicted / t.total_s - 1.0) < 0.10, (t.map_name, predicted, t.total_s)
    assert abs(errors(trials, model)["mean_rel_error"]) < 0.05
