"""Paired comparisons: runs pair by seed, failures count at the time limit and are counted, targets per baseline."""

import pytest

from mjexplore.experiments.paired import compare, summarise


def _row(planner, seed, t, completed=True, map_name="m", robots=3, comm=0.8, limit=600.0):
    return {"map": map_name, "planner": planner, "robots": robots, "comm_success": comm, "seed": seed,
            "completed": completed, "sim_time_s": t if completed else limit, "time_limit_s": limit}


def test_ratio_interval_and_targets():
    rows = [_row("s", k, 80.0 + k) for k in range(6)] + [_row("nearest", k, 100.0 + k) for k in range(6)]
    rows += [_row("nearest", 9, 50.0)]  # unpaired: ignored
    (cell,) = compare(rows, "s", "nearest", 0.9)
    assert cell.seeds == 6
    assert cell.ratio == pytest.approx(82.5 / 102.5, abs=1e-3)
    assert cell.ratio_ci95[0] <= cell.ratio <= cell.ratio_ci95[1]
    assert cell.meets_target
    out = summarise(rows, "s", ["nearest", "infogain"])
    assert out["baselines"]["nearest"]["cells_meeting_target"] == 1
    assert out["baselines"]["infogain"]["cells"] == 0


def test_a_failure_counts_at_the_limit_and_blocks_the_target():
    rows = [_row("s", 0, 10.0), _row("s", 1, 0.0, completed=False)]
    rows += [_row("infogain", 0, 300.0), _row("infogain", 1, 300.0)]
    (cell,) = compare(rows, "s", "infogain", 0.95)
    assert cell.method_mean_s == pytest.approx((10.0 + 600.0) / 2)
    assert cell.method_failures == 1 and cell.baseline_failures == 0
    assert cell.ratio < 1.1 and not cell.meets_target  # slower by the failure, and failing more often


def test_overlapping_folders_are_refused_and_a_cell_needs_every_baseline():
    from mjexplore.errors import MjexploreError

    rows = [_row("s", 0, 50.0), _row("nearest", 0, 100.0)]
    with pytest.raises(MjexploreError, match="twice"):
        compare(rows + [_row("s", 0, 60.0)], "s", "nearest", 0.9)
    out = summarise(rows, "s", ["nearest", "infogain"])
    assert out["cells_compared"] == 0 and out["cells_meeting_every_target"] == 0


def test_markdown_lists_every_cell():
    from mjexplore.experiments.paired import markdown

    rows = [_row("s", k, 80.0, map_name=m) for k in range(3) for m in ("a", "b")]
    rows += [_row("nearest", k, 100.0, map_name=m) for k in range(3) for m in ("a", "b")]
    text = markdown(summarise(rows, "s", ["nearest"]))
    assert text.count("| 0.80 [0.80, 0.80] **met** |") == 2 and "Every target met in 2 of 2 cells." in text


def test_committed_csvs_compare_without_their_run_folders(tmp_path, capsys):
    import json

    from mjexplore.experiments.paired import main
    from mjexplore.experiments.runs import COLUMNS, _csv_line

    def write(path, planner, times):
        lines = [_csv_line(COLUMNS)]
        for seed, t in enumerate(times):
            row = {c: "" for c in COLUMNS} | {"key": f"m|{planner}|3|0.8|{seed}", "map": "m", "planner": planner,
                                               "robots": 3, "comm_success": 0.8, "seed": seed, "time_limit_s": 600.0,
                                               "completed": True, "termination_reason": "coverage", "coverage": 0.99,
                                               "sim_time_s": t}
            lines.append(_csv_line([row[c] for c in COLUMNS]))
        path.write_text("".join(lines))

    write(tmp_path / "a.csv", "s", [80.0, 81.0, 82.0])
    write(tmp_path / "b.csv", "nearest", [100.0, 100.0, 101.0])
    assert main(["--csv", str(tmp_path / "a.csv"), str(tmp_path / "b.csv"), "--method", "s", "--baselines",
                 "nearest", "--out", str(tmp_path / "r.json")]) == 0
    assert json.loads((tmp_path / "r.json").read_text())["baselines"]["nearest"]["cells"] == 1
    capsys.readouterr()
    assert main(["--csv", str(tmp_path / "nope.csv"), "--method", "s"]) == 2
    err = capsys.readouterr().err
    assert "nope.csv" in err and len(err.strip().splitlines()) == 1


def test_pooled_ratio_is_the_geometric_mean_of_the_cells_with_an_interval():
    from mjexplore.experiments.paired import pooled_ratio

    rows = [_row("s", k, 50.0 + k, map_name="a") for k in range(5)] + [_row("b", k, 100.0, map_name="a") for k in range(5)]
    rows += [_row("s", k, 200.0 + 10 * k, map_name="c") for k in range(5)]
    rows += [_row("b", k, 100.0, map_name="c") for k in range(5)]
    gm, (lo, hi), cells = pooled_ratio(rows, "s", "b")
    ra, rc = 52.0 / 100.0, 220.0 / 100.0
    assert cells == 2 and gm == pytest.approx((ra * rc) ** 0.5)
    assert lo < gm < hi and hi / lo < 1.2  # narrow: the seeds barely differ
    assert pooled_ratio(rows, "s", "nobody") is None
    assert summarise(rows, "s", ["b"])["baselines"]["b"]["geometric_mean_ci95"] == [round(lo, 6), round(hi, 6)]
    # The markdown prints the pooled figures as docs/results.md does, from the unrounded ones.
    from mjexplore.experiments.paired import markdown

    assert f"geometric mean ratio {gm:.2f} [{lo:.2f}, {hi:.2f}]." in markdown(summarise(rows, "s", ["b"]))
