"""Bad input through the command line: one line on stderr, exit status 2, no traceback, nothing hangs or is lost.

Flags generated from config dataclasses refuse a NaN or infinity while parsing (one argparse error line naming
the flag); every other bad value is refused by the config or the command in one line.
"""

import json
import math
import pickle
import subprocess
import sys

import pytest

from mjexplore.app.cli import main
from mjexplore.navigation.control import ControllerConfig
from mjexplore.errors import ConfigError
from mjexplore.sim.kinematic import KinematicConfig
from mjexplore.mapping.occupancy import OccupancyConfig
from mjexplore.navigation.navigator import NavigatorConfig
from mjexplore.planning.costmap import CostmapConfig
from mjexplore.sim.physics import OdometryNoise, SimConfig
from mjexplore.navigation.traffic import TrafficConfig


def one_line_error(capsys, *argv) -> str:
    """The error line of a command that must fail in one line (and not run)."""
    code = main(list(argv))
    out, err = capsys.readouterr()
    assert code == 2 and out == "", (code, out, err)
    assert err.startswith("mjexplore: error: ") and err.count("\n") == 1, err
    return err


def parse_error(capsys, *argv) -> str:
    """argparse's refusal: one line, ``mjexplore VERB: error: ...``."""
    with pytest.raises(SystemExit) as exc:
        main(list(argv))
    out, err = capsys.readouterr()
    assert exc.value.code == 2 and out == "" and "Traceback" not in err, err
    assert err.count("\n") == 1 and err.startswith("mjexplore") and ": error: " in err, err
    return err.rstrip("\n")


# ------------------------------------------------------------------------------------- float options
NON_FINITE_FLAGS = [
    ("world", "--lidar-max-range-m", "inf", "LidarConfig.max_range_m"),
    ("world", "--lidar-rate-hz", "inf", "LidarConfig.rate_hz"),
    ("world", "--lidar-fov-rad", "nan", "LidarConfig.fov_rad"),
    ("world", "--world-wall-height-m", "inf", "WorldConfig.wall_height_m"),
    ("world", "--world-timestep-s", "nan", "WorldConfig.timestep_s"),
    ("world", "--world-spawn-clearance-m", "inf", "WorldConfig.spawn_clearance_m"),
    ("world", "--world-spawn-cluster-radius-m", "nan", "WorldConfig.spawn_cluster_radius_m"),
    ("world", "--robot-wheel-radius-m", "nan", "RobotParams.wheel_radius_m"),
    ("world", "--robot-chassis-mass-kg", "inf", "RobotParams.chassis_mass_kg"),
    ("explore", "--lidar-noise-angle-sigma-rad", "inf", "LidarNoise.angle_sigma_rad"),  # hung for ever
    ("explore", "--lidar-noise-range-sigma-m", "nan", "LidarNoise.range_sigma_m"),  # "completed" at coverage 0
    ("explore", "--lidar-noise-range-sigma-m", "inf", "LidarNoise.range_sigma_m"),  # "covered" 99.8 % in 0.1 s
    ("explore", "--lidar-noise-range-sigma-frac", "-inf", "LidarNoise.range_sigma_frac"),
    ("explore", "--lidar-noise-dropout-prob", "nan", "LidarNoise.dropout_prob"),
    ("explore", "--lidar-noise-spurious-prob", "inf", "LidarNoise.spurious_prob"),
    ("explore", "--comm-range-m", "nan", "CommConfig.range_m"),
    ("explore", "--comm-outage-s", "inf", "CommConfig.outage_s"),
    ("explore", "--comm-period-s", "nan", "CommConfig.period_s"),
    ("explore", "--explore-coverage-goal", "nan", "ExploreConfig"),
    ("explore", "--explore-control-period-s", "inf", "ExploreConfig.control_period_s"),
    ("explore", "--explore-goal-check-period-s", "nan", "ExploreConfig.goal_check_period_s"),
    ("explore", "--explore-idle-redecide-s", "inf", "ExploreConfig.idle_redecide_s"),
    ("explore", "--explore-goal-explored-radius-m", "inf", "ExploreConfig.goal_explored_radius_m"),
    ("explore", "--explore-blacklist-radius-m", "nan", "ExploreConfig.blacklist_radius_m"),
    ("explore", "--explore-curve-period-s", "inf", "ExploreConfig.curve_period_s"),
    ("explore", "--explore-trail-period-s", "nan", "ExploreConfig.trail_period_s"),
    ("explore", "--occupancy-l-max", "inf", "OccupancyConfig.l_max"),
]


@pytest.mark.parametrize("verb, flag, value, field", NON_FINITE_FLAGS)
def test_generated_float_flags_refuse_nan_and_inf_while_parsing(capsys, tmp_path, verb, flag, value, field):
    argv = [verb, "tiny/room5", f"{flag}={value}"] + (["--out", str(tmp_path)] if verb == "explore" else [])
    line = parse_error(capsys, *argv)
    assert f"argument {flag}: " in line and field in line and value in line


def test_infinity_passes_where_it_means_unlimited(capsys, tmp_path):
    code = main(["explore", "tiny/room5", "--comm-range-m", "inf", "--time-limit", "5", "--out", str(tmp_path)])
    assert code == 0, capsys.readouterr().err
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["config"]["comm"]["range_m"] == math.inf


OUT_OF_RANGE = [
    ("world", ["--lidar-n-beams", "0"], "LidarConfig.n_beams"),
    ("world", ["--lidar-fov-rad", "7"], "LidarConfig.fov_rad"),
    ("world", ["--world-render-size-px", "0"], "WorldConfig.render_size_px"),
    ("world", ["--world-spawn-separation-m", "-1"], "WorldConfig.spawn_separation_m"),
    ("world", ["--robot-max-speed-mps", "0"], "RobotParams.max_speed_mps"),
    ("world", ["--cell-size", "inf"], "cell"),
    ("explore", ["--lidar-noise-angle-sigma-rad", "1e39"], "LidarNoise.angle_sigma_rad"),  # float32 overflow: hung
    ("explore", ["--lidar-noise-dropout-prob", "1.5"], "LidarNoise.dropout_prob"),
    ("explore", ["--lidar-noise-range-sigma-m", "-0.1"], "LidarNoise.range_sigma_m"),
    ("explore", ["--comm-success", "nan"], "CommConfig.success_prob"),
    ("explore", ["--comm-range-m", "-1"], "CommConfig.range_m"),
    ("explore", ["--comm-period-s", "0"], "CommConfig.period_s"),
    ("explore", ["--explore-coverage-goal", "1.5"], "coverage goal"),
    ("explore", ["--explore-control-period-s", "0"], "ExploreConfig.control_period_s"),
    ("explore", ["--explore-frontier-min-size-cells", "0"], "ExploreConfig.frontier_min_size_cells"),
    ("explore", ["--frame-period", "nan", "--video", "v.mp4"], "--frame-period"),
    ("explore", ["--frame-size", "4", "--video", "v.mp4"], "--frame-size"),
    ("demo", ["--seconds", "nan"], "--seconds"),
    ("demo", ["--seconds", "inf"], "--seconds"),
    ("demo", ["--size", "0"], "--size"),
    ("goto", ["--start", "1.5,1.5", "--goal", "3,3", "--time-limit", "nan"], "--time-limit"),
    ("goto", ["--start", "1.5,1.5", "--goal", "3,3", "--time-limit", "-1"], "--time-limit"),
    ("bench", ["--seconds", "nan"], "--seconds"),
]


@pytest.mark.parametrize("verb, flags, needle", OUT_OF_RANGE)
def test_out_of_range_values_are_one_line(capsys, tmp_path, verb, flags, needle):
    argv = ["bench", "sim"] if verb == "bench" else [verb]
    argv += ["tiny/room5"] + [str(tmp_path / f) if f == "v.mp4" else f for f in flags]
    if verb in ("explore", "demo"):
        argv += ["--out", str(tmp_path)]
    assert needle in one_line_error(capsys, *argv)


@pytest.mark.parametrize("argv", [
    ["explore", "tiny/four_rooms", "--robots", "1", "--lidar-noise-angle-sigma-rad", "inf"],
    ["explore", "tiny/four_rooms", "--robots", "1", "--lidar-noise-angle-sigma-rad", "1e39"],
])
def test_noise_that_hung_the_mission_is_refused_at_once(tmp_path, argv):
    proc = subprocess.run([sys.executable, "-m", "mjexplore.app.cli", *argv, "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "angle_sigma_rad" in proc.stderr.splitlines()[-1]
    assert not (tmp_path / "metrics.json").exists()


# ------------------------------------------------------------------------ configs behind the CLI options
@pytest.mark.parametrize("make, field", [
    (lambda: NavigatorConfig(replan_period_s=math.inf), "NavigatorConfig.replan_period_s"),
    (lambda: NavigatorConfig(max_stuck_replans=-1), "NavigatorConfig.max_stuck_replans"),
    (lambda: NavigatorConfig(snap_radius_m=math.nan), "NavigatorConfig.snap_radius_m"),
    (lambda: NavigatorConfig(dither_time_s=math.nan), "NavigatorConfig.dither_time_s"),
    (lambda: ControllerConfig(slow_down_m=0.0), "ControllerConfig.slow_down_m"),
    (lambda: ControllerConfig(lookahead_m=math.inf), "ControllerConfig.lookahead_m"),
    (lambda: CostmapConfig(robot_radius_m=math.inf), "CostmapConfig.robot_radius_m"),
    (lambda: KinematicConfig(integration_dt_s=math.inf), "KinematicConfig.integration_dt_s"),
    (lambda: KinematicConfig(scan_distance_m=math.nan), "KinematicConfig.scan_distance_m"),
    (lambda: KinematicConfig(contact_bisections=-1), "KinematicConfig.contact_bisections"),
    (lambda: TrafficConfig(sense_m=math.nan), "TrafficConfig.sense_m"),
    (lambda: TrafficConfig(ahead_rad=4.0), "TrafficConfig.ahead_rad"),
    (lambda: TrafficConfig(back_off_mps=-0.1), "TrafficConfig.back_off_mps"),
    (lambda: OccupancyConfig(l_max=math.inf), "OccupancyConfig.l_max"),
    (lambda: OccupancyConfig(l_hit=math.nan), "OccupancyConfig.l_hit"),
    (lambda: SimConfig(max_tilt_rad=math.nan), "SimConfig.max_tilt_rad"),
    (lambda: SimConfig(collision_gap_s=-1.0), "SimConfig.collision_gap_s"),
    (lambda: OdometryNoise(trans_sigma_frac=math.inf), "OdometryNoise.trans_sigma_frac"),
])
def test_every_config_names_the_field_and_value_it_refuses(make, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")) as exc:
        make()
    assert isinstance(exc.value, ValueError) and "got " in str(exc.value)


def test_infinity_stays_allowed_where_it_disables_something():
    assert KinematicConfig(scan_turn_rad=math.inf, max_accel_mps2=math.inf).scan_turn_rad == math.inf


def test_integer_fields_refuse_floats_and_bools():
    from mjexplore.world.lidar import LidarConfig

    for bad in (2.0, True):
        with pytest.raises(ConfigError, match="LidarConfig.n_beams must be an integer"):
            LidarConfig(n_beams=bad)


# ----------------------------------------------------------------------------------------------- maps
@pytest.mark.parametrize("spec", ["/nonexistent/folder/map", "*", "room-*", "tiny/*", "tiny/room?"])
def test_map_names_are_matched_exactly_never_as_patterns(capsys, spec):
    assert "no such map file or bundled map" in one_line_error(capsys, "world", spec)


def test_a_corrupt_pgm_is_one_line_without_opencv_noise(capfd, tmp_path):
    bad = tmp_path / "bad.pgm"
    bad.write_bytes(b"P5\n10 10\n255\nabc")  # 3 of 100 pixels
    assert main(["world", str(bad)]) == 2
    out, err = capfd.readouterr()  # OpenCV logs from C++ straight to fd 2
    assert out == "" and err.count("\n") == 1 and "cannot decode image" in err, err


@pytest.mark.parametrize("data", [
    b"\x89PNG\r\n\x1a\n" + bytes(range(7, 107)),  # the signature, then garbage: its "size" is noise
    b"\x89PNG\r\n\x1a\n\x00\x00\x00\x0dIHDRgarbage-garbage-garbage",
    b"",  # OpenCV asserts on an empty buffer
])
def test_a_garbage_png_is_called_corrupt(capfd, tmp_path, data):
    bad = tmp_path / "bad.png"
    bad.write_bytes(data)
    assert main(["world", str(bad)]) == 2
    out, err = capfd.readouterr()
    assert out == "" and err.count("\n") == 1 and "cannot decode image" in err and "too large" not in err, err


# ---------------------------------------------------------------------------------------------- seeds
@pytest.mark.parametrize("argv", [
    ["world", "tiny/room5"],
    ["demo", "tiny/room5", "--seconds", "0.1"],
    ["goto", "tiny/room5", "--start", "1.5,1.5", "--goal", "3,3"],
    ["explore", "tiny/room5"],
    ["bench", "sim", "tiny/room5", "--seconds", "0.1"],
])
def test_negative_seeds_are_refused(capsys, tmp_path, argv):
    if argv[0] in ("demo", "explore"):
        argv = argv + ["--out", str(tmp_path)]
    assert "--seed must be an integer >= 0, got -1" in one_line_error(capsys, *argv, "--seed", "-1")


def test_benchmark_refuses_a_negative_seed_count(capsys, tmp_path):
    err = one_line_error(capsys, "benchmark", "--maps", "tiny/room5", "--planners", "nearest", "--robots", "1",
                         "--seeds", "-1", "--out", str(tmp_path))
    assert "seeds" in err


# ------------------------------------------------------------------------------------ output folders
@pytest.fixture
def no_mission(monkeypatch):
    """Fail the test if a mission starts: a bad output folder must be refused before it."""
    import mjexplore.mission.runner

    def explore(exp):
        raise AssertionError("the mission ran although its results could not be written")

    monkeypatch.setattr(mjexplore.mission.runner, "explore", explore)


def test_out_under_a_file_is_refused(capsys, tmp_path, no_mission):
    (tmp_path / "file.txt").write_text("x")
    err = one_line_error(capsys, "explore", "tiny/room5", "--out", str(tmp_path / "file.txt" / "sub"))
    assert "--out" in err and "cannot write" in err


def test_out_whose_metrics_name_is_a_folder_is_refused_before_the_mission(capsys, tmp_path, no_mission):
    (tmp_path / "metrics.json").mkdir()
    err = one_line_error(capsys, "explore", "tiny/room5", "--out", str(tmp_path))
    assert "--out" in err and "metrics.json is a folder" in err


@pytest.mark.parametrize("video", ["file.txt/v.mp4", "taken.mp4"])
def test_an_unwritable_video_is_refused_before_the_mission(capsys, tmp_path, no_mission, video):
    (tmp_path / "file.txt").write_text("x")
    (tmp_path / "taken.mp4").mkdir()
    err = one_line_error(capsys, "explore", "tiny/room5", "--out", str(tmp_path / "out"),
                         "--video", str(tmp_path / video))
    assert "--video" in err


# ---------------------------------------------------------------------------------------- checkpoints
def _foreign_checkpoint(path):
    """A torch file holding a Python object: torch's refusal advises weights_only=False."""
    import fractions

    import torch

    torch.save({"format": "mjexplore-mrsac-1", "x": fractions.Fraction(1, 3)}, path)


@pytest.mark.parametrize("write", [
    _foreign_checkpoint,
    lambda p: p.write_bytes(pickle.dumps({"x": 1j})),  # a plain pickle (protocol 4: torch warns about it)
    lambda p: p.write_bytes(b"PK\x03\x04 truncated zip"),
])
def test_a_bad_checkpoint_is_one_line_that_never_advises_weights_only_false(capsys, tmp_path, write):
    ckpt = tmp_path / "bad.pt"
    write(ckpt)
    err = one_line_error(capsys, "explore", "tiny/four_rooms", "--robots", "3", "--planner", "mrsac",
                         "--full-comm", "--checkpoint", str(ckpt), "--out", str(tmp_path / "out"))
    assert "not a valid mjexplore checkpoint" in err and "weights_only" not in err


def test_a_checkpoint_whose_weights_do_not_fit_is_one_line(capsys, tmp_path):
    import torch

    from mjexplore.paths import CHECKPOINT_DIR

    payload = torch.load(CHECKPOINT_DIR / "mrsac-3robots.pt", weights_only=True)
    payload["actor_config"]["lstm_hidden"] += 1
    torch.save(payload, tmp_path / "bad.pt")
    err = one_line_error(capsys, "explore", "tiny/four_rooms", "--robots", "3", "--planner", "mrsac",
                         "--full-comm", "--checkpoint", str(tmp_path / "bad.pt"), "--out", str(tmp_path / "out"))
    assert "not a valid mjexplore checkpoint" in err


def test_distill_refuses_an_unknown_variant_before_any_work(capsys, tmp_path):
    line = parse_error(capsys, "distill", "--teacher", str(tmp_path / "t.pt"), "--records", str(tmp_path),
                       "--variant", "13", "--out", str(tmp_path / "out"))
    assert "--variant" in line and "13" in line


@pytest.mark.parametrize("argv, expect", [
    (["explore", "room-32-32-4"], "--out"),  # a required flag missing
    (["world", "room-32-32-4", "--no-such-flag"], "--no-such-flag"),
    (["explore", "room-32-32-4", "--out", "x", "--robots", "three"], "--robots"),
])
def test_argparse_refusals_are_one_line(capsys, argv, expect):
    assert expect in parse_error(capsys, *argv)
