"""The command line: JSON contracts, one-line errors with exit status 2, files written."""

import json
import subprocess
import sys

import pytest

from mjexplore.app.cli import main


def run_cli(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_world_prints_the_json_summary(capsys, tmp_path):
    xml = tmp_path / "w.xml"
    code, out, err = run_cli(capsys, "world", "tiny/two_rooms", "--robots", "2", "--seed", "3", "--save-xml", str(xml))
    assert code == 0, err
    summary = json.loads(out)
    for key in ("ngeom", "n_wall_boxes", "free_area_m2", "build_time_s"):
        assert key in summary
    assert summary["robots"] == 2 and summary["free_area_m2"] == 46.0
    assert xml.read_text().startswith("<mujoco")


def test_config_flags_come_from_the_dataclasses(capsys):
    code, out, _ = run_cli(capsys, "world", "tiny/room5", "--lidar-n-beams", "90", "--world-wall-height-m", "2.5")
    assert code == 0
    assert json.loads(out)["nsensor"] == 90
    code, _, err = run_cli(capsys, "world", "tiny/room5", "--lidar-n-beams", "0")
    assert code == 2 and "n_beams" in err


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["world", "no-such-map"], "no such map file or bundled map"),
        (["world", "maps/missing.map"], "no such map file"),
        (["world", "tiny/room5", "--robots", "9"], "between 0 and 8"),
        (["world", "tiny/room5", "--robots", "3", "--world-spawn-separation-m", "5"], "robots fit"),
        (["world", "maze:abc"], "seed must be an integer"),
        (["world", "tiny/room5", "--cell-size", "-1"], "--cell-size"),
        (["explore", "tiny/room5", "--robots", "0", "--out", "/tmp/never"], "--robots"),
        (["explore", "tiny/room5", "--time-limit", "inf", "--out", "/tmp/never"], "--time-limit"),
        (["bench", "sim", "tiny/room5", "--robots", "0"], "--robots"),
        (["bench", "sim", "tiny/room5", "--repeats", "0"], "--repeats"),
    ],
)
def test_bad_input_is_one_clear_line(capsys, argv, needle):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2 and out == ""
    assert needle in err and err.count("\n") == 1 and err.startswith("mjexplore: error:")


def test_bad_map_file_names_file_and_line(capsys, tmp_path):
    bad = tmp_path / "bad.map"
    bad.write_text("type octile\nheight 2\nwidth 3\nmap\n...\n.x.\n")
    code, _, err = run_cli(capsys, "world", str(bad))
    assert code == 2 and f"{bad}:6:" in err and "'x'" in err


def test_demo_writes_a_picture_and_summary(capsys, tmp_path):
    code, out, err = run_cli(capsys, "demo", "tiny/two_rooms", "--robots", "2", "--seconds", "1", "--out",
                             str(tmp_path), "--size", "160")
    assert code == 0, err
    result = json.loads(out)
    import cv2

    img = cv2.imread(result["picture"])
    assert img.shape == (160, 160, 3) and img.std() > 5  # a real render, not a blank frame
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["sim_time_s"] == pytest.approx(1.0) and len(summary["final_poses"]) == 2


def test_bench_sim_reports_both_factors(capsys):
    import os

    import cv2

    before = (os.sched_getaffinity(0), cv2.getNumThreads())
    code, out, _ = run_cli(capsys, "bench", "sim", "tiny/two_rooms", "--robots", "2", "--seconds", "1")
    assert code == 0
    assert (os.sched_getaffinity(0), cv2.getNumThreads()) == before  # measured on one core, then released
    row = json.loads(out)
    assert row["real_time_factor"] > 0 and row["bare_physics_real_time_factor"] > 0
    assert row["sim_seconds"] == pytest.approx(1.0)


def test_console_script_runs_without_a_traceback():
    proc = subprocess.run([sys.executable, "-m", "mjexplore.app.cli", "world", "nowhere"], capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


@pytest.mark.parametrize("verb", [["world"], ["demo"], ["goto"], ["explore"], ["benchmark"], ["train", "sac"],
                                  ["distill"], ["bench", "sim"]])
def test_every_verb_prints_its_help(verb, capsys):
    # Flags generated from dataclass docstrings must survive argparse's %-formatting ("13 % longer").
    with pytest.raises(SystemExit) as exc:
        main([*verb, "--help"])
    assert exc.value.code == 0 and "usage:" in capsys.readouterr().out


def test_a_classic_exploration_does_not_import_torch():
    """torch takes 1.5-2 s to import: the CLI, the runner and the classic planners do without it."""
    code = ("import sys, mjexplore.app.cli, mjexplore.mission.runner, mjexplore.experiments.sweep, mjexplore.viz.video\n"
            "from mjexplore.policies.registry import make_selector, planner_names\n"
            "[make_selector(p) for p in ('nearest', 'infogain', 'minpos', 'random')]\n"
            "assert {'mrsac', 'student'} <= set(planner_names())\n"
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
