"""Map panel pixels, side-by-side composition and H.264 videos that OpenCV reads back."""

import cv2
import numpy as np
import pytest

from mjexplore.mapping.cells import FREE, OCCUPIED, UNKNOWN
from mjexplore.maps.grid import GridMap
from mjexplore.viz.video import (
    MapPanelStyle,
    RobotMarker,
    VideoWriter,
    compose_side_by_side,
    draw_map_panel,
    save_png,
    world_to_panel_px,
)

STYLE = MapPanelStyle()


def rgb(color) -> np.ndarray:
    return np.round(255 * np.asarray(color)).astype(int)


def frame_for(classes: np.ndarray, cell_m: float = 0.25, origin=(-3.0, 2.0)) -> GridMap:
    return GridMap(np.zeros(classes.shape, dtype=bool), cell_m, origin)


def panel(classes, frame, size_px=256, robots=(), frontiers=np.zeros((0, 2)), links=(), lines=()):
    return draw_map_panel(classes, frame, size_px, robots, frontiers, links, lines, STYLE)


def close_to(img: np.ndarray, v: int, u: int, color, tol: int = 3) -> bool:
    return bool(np.abs(img[v, u].astype(int) - rgb(color)).max() <= tol)


def near(img: np.ndarray, v: int, u: int, color, tol: int = 60, r: int = 2) -> bool:
    """Some pixel within ``r`` of (u, v) has ``color`` (anti-aliased thin lines spread over two pixels)."""
    window = img[max(0, v - r) : v + r + 1, max(0, u - r) : u + r + 1].astype(int)
    return bool((np.abs(window - rgb(color)).max(axis=2) <= tol).any())


def read_video(path):
    cap = cv2.VideoCapture(str(path))
    assert cap.isOpened()
    fourcc = int(cap.get(cv2.CAP_PROP_FOURCC)).to_bytes(4, "little").decode("ascii", "replace").lower()
    frames = []
    while True:
        ok, bgr = cap.read()
        if not ok:
            break
        frames.append(bgr[..., ::-1])
    cap.release()
    return fourcc, frames


def test_panel_colours_size_and_row_zero_at_top():
    classes = np.full((20, 40), FREE, dtype=np.int8)
    classes[:, 20:] = OCCUPIED  # right half occupied
    classes[10:, :5] = UNKNOWN  # lower-left block unknown
    classes[0, 0] = OCCUPIED  # top-left cell (row 0: max y)
    img = panel(classes, frame_for(classes), size_px=200)
    assert img.shape == (200, 200, 3) and img.dtype == np.uint8
    # 40 wide -> 5 px per cell; 20 rows -> 100 px tall, letterboxed from v = 50 to 150.
    assert close_to(img, 52, 2, STYLE.occupied)  # row 0, col 0
    assert close_to(img, 52, 8, STYLE.free)  # row 0, col 1
    assert close_to(img, 80, 60, STYLE.free)
    assert close_to(img, 80, 150, STYLE.occupied)
    assert close_to(img, 140, 10, STYLE.unknown)  # row 18, col 2
    assert close_to(img, 10, 100, STYLE.background) and close_to(img, 190, 100, STYLE.background)


def test_panel_flipped_map_has_the_wall_at_the_bottom():
    classes = np.full((8, 8), FREE, dtype=np.int8)
    classes[-1, 0] = OCCUPIED  # bottom-left cell (min y)
    img = panel(classes, frame_for(classes), size_px=64)
    assert close_to(img, 60, 3, STYLE.occupied) and close_to(img, 3, 3, STYLE.free)


def test_shrunk_panel_keeps_thin_walls():
    classes = np.full((300, 300), FREE, dtype=np.int8)
    classes[:, 150] = OCCUPIED  # a one-cell wall that nearest sampling at 100 px misses (it samples 3i + 1)
    img = panel(classes, frame_for(classes), size_px=100)
    assert (np.abs(img[:, 45:55].astype(int) - rgb(STYLE.occupied)).max(axis=2) <= 3).any(axis=1).all()


def test_world_to_panel_px_agrees_with_world_to_cell():
    classes = np.full((12, 30), FREE, dtype=np.int8)
    frame = frame_for(classes, cell_m=0.5, origin=(1.5, -4.0))
    rng = np.random.default_rng(0)
    w, h = frame.size_m
    xy = np.column_stack([rng.uniform(1.5, 1.5 + w, 500), rng.uniform(-4.0, -4.0 + h, 500)])
    uv = world_to_panel_px(xy, frame, 300)  # 10 px per cell, map from v = 90 to 210
    row, col = frame.world_to_cell(xy[:, 0], xy[:, 1])
    np.testing.assert_array_equal(np.floor(uv[:, 0] / 10).astype(int), col)
    np.testing.assert_array_equal(np.floor((uv[:, 1] - 90) / 10).astype(int), row)
    cx, cy = frame.cell_to_world(3, 7)
    np.testing.assert_allclose(world_to_panel_px([cx, cy], frame, 300), [75.0, 125.0])


def test_robots_goals_frontiers_links_and_text_are_drawn_where_expected():
    classes = np.full((32, 32), FREE, dtype=np.int8)
    frame = frame_for(classes, cell_m=0.25, origin=(0.0, 0.0))  # 8 m square, 32 px per metre at 256 px
    red, blue = (0.9, 0.3, 0.2), (0.2, 0.6, 0.9)
    robots = [
        RobotMarker((2.0, 6.0), 0.0, red, trail_xy=np.array([[1.0, 1.0], [1.0, 5.0], [2.0, 6.0]]), goal_xy=(6.0, 6.0)),
        RobotMarker((6.0, 2.0), np.pi / 2, blue, goal_xy=(3.0, 3.0),
                    planned_xy=np.array([[6.0, 3.0]])),
    ]
    img = panel(classes, frame, 256, robots, frontiers=np.array([[4.0, 0.5]]), links=[(0, 1)], lines=["t = 1.0 s"])
    for r in robots:
        u, v = np.floor(world_to_panel_px(r.xy, frame, 256)).astype(int)
        assert close_to(img, v, u, r.color)
    assert (int(2.0 * 32), int((8 - 6.0) * 32)) == (64, 64)  # robot 0 in pixel (64, 64): row flipped from y
    assert close_to(img, 64, 64, red)
    assert near(img, 64, 192, red)  # its goal cross, at (6, 6)
    assert near(img, 64, 128, red)  # the line to it
    faded_red = STYLE.trail_alpha * np.asarray(red) + (1 - STYLE.trail_alpha) * np.asarray(STYLE.free)
    assert near(img, 256 - 3 * 32, 32, faded_red, tol=20)  # its trail, at (1, 3), half transparent
    assert near(img, 256 - int(2.5 * 32), 192, blue)  # robot 1's planned path up to (6, 3)
    assert near(img, 256 - int(3 * 32), 144, blue)  # and on to its goal at (3, 3)
    assert not near(img, 256 - int(2.5 * 32), 160, blue)  # not straight from robot to goal
    assert near(img, 256 - 16, 128, STYLE.frontier, tol=20)
    assert near(img, 128, 128, STYLE.link)  # midpoint of the link
    assert close_to(img, 200, 128, STYLE.free)  # nothing drawn there
    a = STYLE.text_box_alpha
    shaded = a * np.asarray(STYLE.text_box) + (1 - a) * np.asarray(STYLE.free)
    assert close_to(img, 1, 1, shaded)  # a semi-transparent box at the top-left
    assert (img[:16, :30].min(axis=2) > 200).any()  # with white text on it


def test_panel_rejects_a_mismatched_frame():
    classes = np.zeros((4, 5), dtype=np.int8)
    with pytest.raises(ValueError, match="frame"):
        panel(classes, GridMap(np.zeros((5, 4), dtype=bool)))
    with pytest.raises(ValueError, match="robot"):
        panel(classes, frame_for(classes), links=[(0, 1)])


@pytest.mark.parametrize("shapes", [((100, 70), (64, 64)), ((160, 160), (250, 250)), ((33, 17), (33, 19))])
def test_compose_side_by_side_sides_are_multiples_of_16(shapes):
    (hl, wl), (hr, wr) = shapes
    out = compose_side_by_side(np.full((hl, wl, 3), 200, np.uint8), np.full((hr, wr, 3), 50, np.uint8))
    h = max(hl, hr)
    wl2, wr2 = round(wl * h / hl), round(wr * h / hr)  # both at the taller height, aspect kept
    assert out.dtype == np.uint8 and out.shape[0] % 16 == 0 and out.shape[1] % 16 == 0
    assert h <= out.shape[0] < h + 16 and wl2 + wr2 <= out.shape[1] < wl2 + wr2 + 16
    assert (out[:h, :wl2] == 200).all() and (out[:h, wl2 : wl2 + wr2] == 50).all()
    assert (out[h:] == 0).all() and (out[:, wl2 + wr2 :] == 0).all()  # black padding


def test_video_has_every_frame_in_h264(tmp_path):
    path = tmp_path / "out" / "run.mp4"
    n = 7
    with VideoWriter(path, fps=10) as video:
        for i in range(n):
            frame = np.zeros((64, 96, 3), np.uint8)
            frame[:, : 10 * (i + 1)] = (255, 0, 0)
            video.write(frame)
        assert not path.exists()  # published only on close
    assert video.frames == n
    fourcc, frames = read_video(path)
    assert fourcc in ("h264", "avc1")
    assert len(frames) == n and frames[0].shape == (64, 96, 3)
    assert frames[-1][32, 60, 0] > 200 and frames[0][32, 60, 0] < 50
    assert sorted(p.name for p in path.parent.iterdir()) == ["run.mp4"]  # no temporary left


def test_video_refuses_a_frame_of_another_size(tmp_path):
    with VideoWriter(tmp_path / "v.mp4") as video:
        video.write(np.zeros((32, 32, 3), np.uint8))
        with pytest.raises(ValueError, match="same size"):
            video.write(np.zeros((48, 32, 3), np.uint8))
        with pytest.raises(ValueError, match="uint8"):
            video.write(np.zeros((32, 32, 3), np.float32))
    assert len(read_video(tmp_path / "v.mp4")[1]) == 1


def test_video_refuses_sides_that_h264_would_rescale(tmp_path):
    with pytest.raises(ValueError, match="multiples of 16"):
        with VideoWriter(tmp_path / "v.mp4") as video:
            video.write(np.zeros((30, 32, 3), np.uint8))
    assert list(tmp_path.iterdir()) == []


def test_exception_inside_with_leaves_no_video(tmp_path):
    path = tmp_path / "run.mp4"
    with pytest.raises(RuntimeError):
        with VideoWriter(path) as video:
            video.write(np.zeros((32, 32, 3), np.uint8))
            raise RuntimeError("crash mid-run")
    assert list(tmp_path.iterdir()) == []


def test_real_world_frames_make_a_video(tmp_path):
    from mjexplore.maps.catalog import resolve_map
    from mjexplore.viz.render import TopDownRenderer
    from mjexplore.sim.physics import Simulation
    from mjexplore.world.builder import ROBOT_COLORS, build_world

    world = build_world(resolve_map("tiny/two_rooms"), 2, seed=0)
    sim = Simulation(world)
    grid = world.grid
    classes = np.where(grid.occupied, OCCUPIED, FREE).astype(np.int8)
    with TopDownRenderer(world, 160) as renderer, VideoWriter(tmp_path / "world.mp4") as video:
        for step in range(3):
            poses = sim.true_poses()
            robots = [RobotMarker(tuple(p[:2]), p[2], ROBOT_COLORS[i]) for i, p in enumerate(poses)]
            map_panel = draw_map_panel(classes, grid, 144, robots, np.zeros((0, 2)), [(0, 1)], [f"step {step}"])
            frame = compose_side_by_side(renderer.render(sim.data), map_panel)
            video.write(frame)
            sim.step(np.full((world.n_robots, 2), 5.0), 0.1)
    save_png(tmp_path / "frame.png", frame)
    assert frame.shape[0] % 16 == 0 and frame.shape[1] % 16 == 0
    fourcc, frames = read_video(tmp_path / "world.mp4")
    assert len(frames) == 3 and frames[0].shape == frame.shape
    assert cv2.imread(str(tmp_path / "frame.png")).shape == frame.shape
