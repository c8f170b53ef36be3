"""The event backend: robots on motion-model timetables, scans on the truth grid, time from event to event."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

from mjexplore.app.cli import main
from mjexplore.envs import EnvConfig, TeamExploreEnv, sample_mask
from mjexplore.maps.catalog import resolve_map
from mjexplore.mapping import OccupancyConfig, OccupancyMap
from mjexplore.mission.comm import CommConfig
from mjexplore.mission.runner import Exploration, ExploreConfig, explore
from mjexplore.navigation.navigator import Navigator, NavStatus
from mjexplore.policies.registry import make_selector
from mjexplore.sim.event import EventConfig, EventSimulation
from mjexplore.sim.motion import MotionModel, timetable
from mjexplore.sim.raycast import GridLidar
from mjexplore.world.builder import build_world


@pytest.fixture(scope="module")
def corridor():
    return build_world(resolve_map("tiny/corridor"), 1, seed=0)


def _straight(world, length_m: float) -> np.ndarray:
    x, y, _ = world.start_poses[0]
    return np.column_stack([x + np.linspace(0, length_m, 9), np.full(9, y)])


def test_a_robot_follows_its_timetable_and_scans_every_scan_distance(corridor):
    sim = EventSimulation(corridor, event=EventConfig(scan_distance_m=0.5))
    path = _straight(corridor, 2.0)
    sim.follow(0, path, np.ones(len(path)), from_rest=True)
    table = timetable(path, corridor.start_poses[0][2], MotionModel.default(), np.ones(len(path)))
    assert sim.arrival_s(0) == pytest.approx(table.total_s)
    scans_at = []
    while math.isfinite(sim.next_scan_s(0)):
        sim.advance_to(sim.next_scan_s(0))
        sweep = sim.scan(np.array([0]))
        assert sweep[0] is not None and sweep[0].time_s == sim.time_s
        scans_at.append(sim.distance_m[0])
    np.testing.assert_allclose(np.diff([0.0, *scans_at]), 0.5, atol=1e-6)  # one scan per half metre of path
    sim.advance_to(sim.arrival_s(0) + 5.0)
    assert not sim.driving(0)
    assert sim.distance_m[0] == pytest.approx(table.final_arc_m)  # it stops the goal tolerance short
    assert sim.true_poses()[0, 0] == pytest.approx(path[0, 0] + table.final_arc_m)
    assert sim.collisions.sum() == 0
    with pytest.raises(ValueError, match="time cannot go back"):
        sim.advance_to(0.0)
    with pytest.raises(RuntimeError, match="not stepped"):
        sim.step(np.zeros((1, 2)), 0.1)


def test_scans_are_the_grid_lidar_and_refreshes_only_scan_robots_that_moved():
    world = build_world(resolve_map("tiny/four_rooms"), 2, seed=0)
    sim = EventSimulation(world)
    raw = GridLidar(world).ranges(sim.true_poses())
    hit = (raw[0] >= 0) & (raw[0] < world.lidar.max_range_m)
    np.testing.assert_allclose(sim.scans[0].ranges_m[hit], raw[0][hit])
    assert sim.refresh_scans(np.arange(2)) == []
    x, y, _ = world.start_poses[1]
    sim.follow(1, np.array([[x, y], [x + 0.5, y]]), np.ones(2), from_rest=True)
    sim.advance_to(0.5)
    (sweep,) = sim.refresh_scans(np.arange(2))
    assert sweep[0] is None and sweep[1] is not None


def test_the_mission_completes_and_is_deterministic_for_a_seed():
    world = build_world(resolve_map("tiny/four_rooms"), 3, seed=2)
    config = ExploreConfig(time_limit_s=300.0, backend="event")
    a = explore(Exploration(world, make_selector("nearest"), config, seed=2))
    b = explore(Exploration(world, make_selector("nearest"), config, seed=2))
    assert a["completed"] and a["termination_reason"] == "coverage"
    assert a["collisions"] == 0 and a["decisions"] > 1
    drop = ("wall_time_s", "real_time_factor", "time_split_s")
    assert {k: v for k, v in a.items() if k not in drop} == {k: v for k, v in b.items() if k not in drop}
    physics = explore(Exploration(world, make_selector("nearest"), ExploreConfig(time_limit_s=300.0), seed=2))
    assert set(a) == set(physics)  # the same record on every backend
    assert a["config"]["backend"] == "event" and a["config"]["event"] == {
        "scan_distance_m": 0.25, "periodic_replans": True, "motion_model": None}


def test_lossy_links_and_a_time_limit_end_a_mission_as_on_the_other_backends():
    world = build_world(resolve_map("room-32-32-4"), 3, seed=0)
    config = ExploreConfig(time_limit_s=30.0, backend="event", comm=CommConfig(success_prob=0.6))
    exp = Exploration(world, make_selector("infogain"), config, seed=0)
    m = explore(exp)
    assert m["termination_reason"] == "time_limit" and m["sim_time_s"] == pytest.approx(30.0)
    physics = explore(Exploration(world, make_selector("infogain"), replace(config, backend="physics"), seed=0))
    # The same 1 s rounds, outages and seeded draws (every robot within range on this map).
    assert m["comm_failures"] > 0 and (m["comm_attempts"], m["comm_failures"]) == (physics["comm_attempts"],
                                                                                   physics["comm_failures"])
    assert m["curve"]["t_s"][-1] == pytest.approx(30.0)


def test_a_wall_seen_on_the_path_replans_and_a_blocked_goal_is_unreachable():
    world = build_world(resolve_map("tiny/corridor"), 1, seed=0)
    frame = OccupancyMap.for_grid(world.grid, OccupancyConfig()).frame
    c = OccupancyConfig()
    nav = Navigator(world.robot_params)
    x, y, yaw = world.start_poses[0]
    pose = np.array([x, y, yaw])
    free = np.full(frame.shape, c.free_below - 1.0, dtype=np.float32)  # all known free: a straight path
    occ = OccupancyMap(frame, c, logodds=free)
    assert nav.set_goal((x + 3.0, y), occ, pose, 0.0) is NavStatus.DRIVING
    assert not nav.replan_due(occ, 0.5)
    assert nav.replan_due(occ, nav.next_replan_s())  # the period is over
    walled = free.copy()
    walled[:, nav.path.cells[len(nav.path.cells) // 2, 1]] = c.occupied_above + 1.0  # a wall across, on the path
    blocked = OccupancyMap(frame, c, logodds=walled)
    assert nav.replan_due(blocked, 0.5, periodic=False)
    assert nav.replan(blocked, pose, 0.5) is NavStatus.UNREACHABLE


def test_the_environment_and_its_views_run_on_the_event_backend():
    env = gym.make("mjexplore/TeamExplore-v0", config=EnvConfig(maps=("tiny/four_rooms",), robots=2, backend="event",
                                                                max_decisions=5))
    obs, info = env.reset(seed=0)
    times = [0.0]
    for _ in range(5):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample(mask=sample_mask(info["action_mask"])))
        assert np.isfinite(reward) and set(info["reward_terms"]) >= {"explored_m2", "distance", "time"}
        assert env.observation_space.contains(obs) and info["sim_time_s"] > times[-1]  # each step drove the team
        times.append(info["sim_time_s"])
        if terminated or truncated:
            break
    from pettingzoo.test import parallel_api_test

    from mjexplore.envs.parallel import ParallelTeamExploreEnv

    parallel_api_test(ParallelTeamExploreEnv(maps=("tiny/four_rooms",), robots=2, backend="event", max_decisions=3),
                      num_cycles=3)


def test_event_episodes_are_reproducible_in_the_env():
    def run():
        env = TeamExploreEnv(EnvConfig(maps=("tiny/two_rooms",), robots=2, backend="event", max_decisions=6))
        obs, info = env.reset(seed=4)
        rng = np.random.default_rng(0)
        out = []
        for _ in range(6):
            mask = info["action_mask"] != 0
            action = np.array([rng.choice(np.flatnonzero(m)) for m in mask])
            obs, reward, terminated, truncated, info = env.step(action)
            out.append((round(float(reward), 9), env.exp.sim.time_s))
            if terminated or truncated:
                break
        return out

    assert run() == run()


def test_explore_cli_takes_backend_and_event_options(tmp_path, capsys):
    video = tmp_path / "v.mp4"
    code = main(["explore", "tiny/four_rooms", "--robots", "2", "--backend", "event", "--event-scan-distance-m",
                 "0.5", "--time-limit", "200", "--out", str(tmp_path), "--video", str(video), "--frame-period", "0.5",
                 "--frame-size", "64", "--view", "orbit", "--no-shadows"])
    assert code == 0, capsys.readouterr().err
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["config"]["backend"] == "event" and m["config"]["event"]["scan_distance_m"] == 0.5
    import cv2

    frames = cv2.VideoCapture(str(video)).get(cv2.CAP_PROP_FRAME_COUNT)
    assert abs(frames - (m["sim_time_s"] / 0.5 + 1)) <= 1.5  # the frame period holds though nothing ticks
    with pytest.raises(SystemExit) as exc:
        main(["explore", "tiny/four_rooms", "--backend", "ticks", "--out", str(tmp_path)])
    assert exc.value.code == 2 and "--backend" in capsys.readouterr().err
    assert main(["explore", "tiny/four_rooms", "--backend", "event", "--event-scan-distance-m", "0",
                 "--out", str(tmp_path / "x")]) == 2
    assert "scan_distance_m" in capsys.readouterr().err
    assert main(["explore", "tiny/four_rooms", "--backend", "event", "--event-motion-model", str(tmp_path / "no.json"),
                 "--out", str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err
    assert "motion_model" in err and "no such file" in err and len(err.strip().splitlines()) == 1
    from mjexplore.sim.motion import MODEL_FILE

    assert main(["explore", "tiny/four_rooms", "--robots", "2", "--backend", "event", "--time-limit", "60",
                 "--event-motion-model", str(MODEL_FILE), "--out", str(tmp_path / "z")]) == 0
    m = json.loads((tmp_path / "z" / "metrics.json").read_text())
    assert m["config"]["event"]["motion_model"] == str(MODEL_FILE)


def test_bench_env_prints_figures_per_backend_and_the_event_ratios(tmp_path, capsys):
    out = tmp_path / "bench.json"
    code = main(["bench", "env", "tiny/four_rooms", "--robots", "2", "--backends", "kinematic", "event",
                 "--episodes", "1", "--seed", "3", "--time-limit", "120", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    printed = json.loads(capsys.readouterr().out)
    assert printed == json.loads(out.read_text())
    for b in ("kinematic", "event"):
        fig = printed["backends"][b]
        assert set(fig) >= {"decisions", "decisions_per_s", "wall_time_s", "sim_time_s", "mean_completion_time_s"}
        assert fig["decisions"] >= 1 and fig["decisions_per_s"] > 0 and 0 < fig["sim_time_s"] <= 120.0
    assert printed["event_vs_kinematic_decisions_ratio"] > 0
    assert "event_vs_physics_decisions_ratio" not in printed  # physics did not run
    for learned in ("mrsac", "student=x.pt", "rollout:2,end"):
        assert main(["bench", "env", "tiny/four_rooms", "--planner", learned, "--episodes", "1"]) == 2
        assert "classic planner" in capsys.readouterr().err
    assert main(["bench", "env", "tiny/four_rooms", "--planner", "infogain:1,x", "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert "--planner" in err and len(err.strip().splitlines()) == 1


def test_bench_env_takes_parameterised_classic_planners(capsys):
    assert main(["bench", "env", "tiny/four_rooms", "--robots", "2", "--backends", "event", "--planner",
                 "infogain:1,2,2", "--episodes", "1", "--time-limit", "60"]) == 0, capsys.readouterr().err
    printed = json.loads(capsys.readouterr().out)
    assert printed["planner"] == "infogain:1,2,2" and printed["backends"]["event"]["decisions"] >= 1


def test_event_config_checks_its_fields():
    with pytest.raises(ValueError, match="scan_distance_m"):
        EventConfig(scan_distance_m=-1.0)
    with pytest.raises(ValueError, match="backend must be"):
        ExploreConfig(backend="events")
    assert EnvConfig(backend="event").explore.event == EventConfig()


def test_training_configs_nest_the_event_options_and_pass_them_to_the_env(tmp_path):
    from mjexplore.errors import MjexploreError
    from mjexplore.learning.config import SacConfig, load_config

    cfg = SacConfig(env={"explore": {"backend": "event", "event": {"scan_distance_m": 0.5}}})
    explore = cfg.episode_env().explore
    assert explore.event == EventConfig(scan_distance_m=0.5) and explore.backend == "event"
    bad = tmp_path / "bad.yaml"
    bad.write_text("env:\n  explore:\n    backend: event\n    event:\n      scan_distance_m: 0\n")
    with pytest.raises(MjexploreError, match=r"bad.yaml:5: .*env.explore.event.scan_distance_m"):
        load_config(bad)
    shipped = load_config("mjexplore/learning/configs/teacher_cpu.yaml")
    assert shipped.env.explore.backend == "event" and shipped.env.explore.event == EventConfig()


def test_a_wall_seen_on_the_way_makes_the_goal_unreachable_in_the_event_loop():
    from mjexplore.mapping.occupancy import CLASS_CHANGED, OCCUPIED_CHANGED

    world = build_world(resolve_map("room-32-32-4"), 2, seed=0)
    exp = Exploration(world, make_selector("nearest"), ExploreConfig(time_limit_s=200.0, backend="event"), seed=0)
    exp.decide()
    goal = np.array(exp.goals[0].xy)
    occ = exp.maps[0]
    r, c = exp.frame.world_to_cell(*goal)
    k = int(np.ceil(1.5 / exp.frame.cell_size_m))
    occ.logodds[max(r - k, 0):r + k + 1, max(c - k, 0):c + k + 1] = occ.config.occupied_above + 1.0  # walled in
    occ._changed(CLASS_CHANGED | OCCUPIED_CHANGED)
    report = exp.run_until_decision()
    assert "r0:unreachable" in report.triggers
    assert any(np.allclose(b, goal) for b in exp.blacklist[0]) and exp.sim.arrival_s(0) == math.inf


def test_benchmark_sweeps_take_a_sim_backend_kept_in_the_folder_conditions(tmp_path, capsys):
    from mjexplore.experiments.runs import CONDITIONS_JSON, RUNS_DIR

    out = tmp_path / "sweep"
    flags = ["benchmark", "--maps", "tiny/room5", "--planners", "nearest", "--robots", "1", "--comm-success", "0.8",
             "--seeds", "1", "--time-limit", "60", "--out", str(out), "--no-progress"]
    assert main([*flags, "--sim-backend", "event"]) == 0, capsys.readouterr().err
    assert json.loads((out / CONDITIONS_JSON).read_text()) == {"sim_backend": "event"}
    run = json.loads(next((out / RUNS_DIR).glob("*.json")).read_text())
    assert run["config"]["backend"] == "event"
    assert main(flags) == 2  # physics runs do not join an event-backend folder
    assert "made under" in capsys.readouterr().err
