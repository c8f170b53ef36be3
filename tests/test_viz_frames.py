"""The video's 3D view, strip, summary picture and background video process, on tiny maps."""

import dataclasses

import cv2
import mujoco
import numpy as np
import pytest

from mjexplore.mapping.cells import FREE, OCCUPIED, UNKNOWN
from mjexplore.maps.catalog import resolve_map
from mjexplore.mission.runner import Exploration, ExploreConfig, explore
from mjexplore.policies.registry import make_selector
from mjexplore.viz.frames import FrameComposer, FrameState, MissionEnd, VideoSetup
from mjexplore.viz.recorder import ExplorationRecorder, VideoError
from mjexplore.viz.scene import VIEWS, BeamSet, SceneRenderer, SceneStyle
from mjexplore.viz.strip import draw_strip, nice_ceiling
from mjexplore.viz.summary import draw_summary
from mjexplore.viz.video import MapPanelStyle, RobotMarker, world_to_panel_px
from mjexplore.world.builder import ROBOT_COLORS, build_world


@pytest.fixture(scope="module")
def world():
    return build_world(resolve_map("tiny/four_rooms"), 2, seed=0)


def posed(world):
    d = mujoco.MjData(world.physics_model)
    mujoco.mj_forward(world.physics_model, d)
    return d


def extent(world):
    g = world.grid
    return (*g.origin_xy_m, *g.size_m)


def colour_near(img, uv, color, r=3, tol=60) -> bool:
    u, v = int(round(uv[0])), int(round(uv[1]))
    win = img[max(0, v - r): v + r + 1, max(0, u - r): u + r + 1].astype(int)
    target = np.round(255 * np.asarray(color)).astype(int)
    return bool((np.abs(win - target).max(axis=-1) <= tol).any())


@pytest.mark.parametrize("view", VIEWS)
def test_projection_finds_each_robot_where_mujoco_draws_it(world, view):
    d = posed(world)
    import copy

    model = copy.copy(world.physics_model)
    model.geom_rgba[world.wall_geom_adr: world.wall_geom_adr + len(world.wall_rects), 3] = 0  # no wall hides a robot
    r = SceneRenderer(model, extent(world), view, 160, world.n_robots)
    try:
        img = r.render(d.qpos)
        bases = np.array([d.xpos[mujoco.mj_name2id(world.physics_model, mujoco.mjtObj.mjOBJ_BODY, f"r{i}/base")]
                          for i in range(world.n_robots)])
        uv, front = r.project(bases + [0, 0, 0.05])
    finally:
        r.close()
    assert front.all()
    for i, p in enumerate(uv):
        assert 0 <= p[0] < 160 and 0 <= p[1] < 160  # the track and orbit cameras keep the team in frame
        assert colour_near(img, p, ROBOT_COLORS[i]), (view, i, p)


def test_top_view_lines_up_with_the_map_panel(world):
    d = posed(world)
    r = SceneRenderer(world.physics_model, extent(world), "top", 128, world.n_robots)
    try:
        r.render(d.qpos)
        g = world.grid
        corners = np.array([[g.origin_xy_m[0] + 0.3, g.origin_xy_m[1] + 0.3],
                            [g.origin_xy_m[0] + g.size_m[0] - 0.3, g.origin_xy_m[1] + g.size_m[1] - 0.3]])
        uv, _ = r.project(np.column_stack([corners, np.zeros(2)]))
    finally:
        r.close()
    assert np.abs(uv - world_to_panel_px(corners, g, 128)).max() < 1.0


def test_beams_are_drawn_in_the_robots_colour_and_orbit_turns(world):
    d = posed(world)
    r = SceneRenderer(world.physics_model, extent(world), "orbit", 128, world.n_robots,
                      SceneStyle(beam_every=1, hit_every=1))
    try:
        bare = r.render(d.qpos)
        azimuth = r.camera.azimuth
        x, y = d.xpos[mujoco.mj_name2id(world.physics_model, mujoco.mjtObj.mjOBJ_BODY, "r0/base"), :2]
        ends = np.array([[x + 1.0, y], [x, y + 1.0]], dtype=np.float32)
        img = r.render(d.qpos, [BeamSet(ends, np.array([True, True]), (1.0, 0.0, 1.0)), None])
        assert r.camera.azimuth != azimuth
        uv, _ = r.project(np.column_stack([ends, np.full(2, r.data.site_xpos[r._lidar_sites[0]][2])]))
    finally:
        r.close()
    assert img.shape == bare.shape == (128, 128, 3)
    for p in uv:
        assert colour_near(img, p, (1.0, 0.0, 1.0), r=1, tol=30)


def test_unknown_view_and_bad_style_are_refused(world):
    with pytest.raises(ValueError, match="view must be one of"):
        SceneRenderer(world.physics_model, extent(world), "side", 64, 2)
    with pytest.raises(ValueError, match="beam_every"):
        SceneStyle(beam_every=0)


def test_nice_ceiling_and_strip():
    assert [nice_ceiling(x) for x in (0.7, 1, 3, 24, 26, 101, 700)] == [1, 1, 5, 25, 50, 200, 1000]
    t = np.linspace(0, 100, 50)
    img = draw_strip(512, 64, ["t = 1 s"], t, t / 100, 200.0)
    assert img.shape == (64, 512, 3)
    curve = np.abs(img.astype(int) - [89, 191, 255]).max(axis=-1) <= 40  # the curve's colour
    assert curve[:, 310:].sum() > 20 and curve[:, :300].sum() == 0


def test_composer_rebuilds_the_map_from_changed_cells_and_keeps_trails(world):
    frame = world.grid
    setup = VideoSetup(model=world.physics_model, frame=frame, n_robots=2, colors=ROBOT_COLORS, caption="test",
                       video_path=None, view="top", size_px=96)
    comp = FrameComposer(setup)
    d = posed(world)
    truth = np.where(frame.occupied, OCCUPIED, FREE).astype(np.int8)
    try:
        def state(t, cells, trail):
            return FrameState(time_s=t, coverage=t / 10, qpos=d.qpos.copy(), changed_cells=cells,
                              changed_classes=truth.reshape(-1)[cells], poses=np.zeros((2, 3)), goals=(None, (1.0, 1.0)),
                              planned=(np.zeros((0, 2)),) * 2, new_trail=(trail, np.zeros((0, 2))), links=((0, 1),),
                              beams=(None, None), decisions=1)

        n = truth.size
        a = comp.add(state(0.0, np.arange(0, n // 2, dtype=np.int32), np.array([[0.5, 0.5]])))
        b = comp.add(state(1.0, np.arange(n // 2, n, dtype=np.int32), np.array([[0.6, 0.5], [0.7, 0.5]])))
        assert (comp.classes == truth).all()
        assert len(comp.trails[0]) == 3 and comp.curve_t == [0.0, 1.0]
        assert a.shape == b.shape and a.shape[1] == 2 * 96 and a.shape[0] % 16 == 0
        pic = comp.summary(MissionEnd(lines=("done",), reached=(np.array([[1.0, 1.0]]), np.zeros((0, 2)))))
        assert pic.shape == (96, 192, 3)
    finally:
        comp.close()


def test_summary_draws_trails_and_goals_reached():
    occ = np.zeros((20, 20), dtype=bool)
    from mjexplore.maps.grid import GridMap

    frame = GridMap(occ, 0.5, (0.0, 0.0))
    classes = np.full((20, 20), FREE, dtype=np.int8)
    classes[:, 15:] = UNKNOWN
    trail = np.array([[1.0, 1.0], [5.0, 1.0], [5.0, 5.0]])
    robots = [RobotMarker((5.0, 5.0), 0.0, (1.0, 0.0, 0.0), trail_xy=trail)]
    img = draw_summary(classes, frame, 128, robots, MissionEnd(("a",), (np.array([[3.0, 8.0]]),), 600.0),
                       np.array([0.0, 10.0]), np.array([0.1, 0.5]), MapPanelStyle())
    assert img.shape == (128, 256, 3)
    for xy in ([3.0, 1.0], [3.0, 8.0]):  # on the trail; a reached goal's ring
        u, v = world_to_panel_px(np.array(xy), frame, 128)
        ring = img[int(v) - 4: int(v) + 5, int(u) - 4: int(u) + 5].astype(int)
        assert ((ring[..., 0] > 180) & (ring[..., 1] < 120)).any(), xy


def _mission(world, seconds):
    return Exploration(world, make_selector("nearest"), ExploreConfig(time_limit_s=seconds), seed=1)


def test_background_video_matches_the_one_drawn_in_process(world, tmp_path):
    pictures = []
    for background in (True, False):
        exp = _mission(world, 12.0)
        rec = ExplorationRecorder(exp, tmp_path / f"{background}.mp4", frame_period_s=1.0, size_px=64,
                                  background=background)
        exp.tick_hooks.append(rec)
        explore(exp)
        rec.close(png_path=tmp_path / f"{background}.png")
        assert rec._proc is None or not rec._proc.is_alive()
        pictures.append(cv2.imread(str(tmp_path / f"{background}.png")))
        cap = cv2.VideoCapture(str(tmp_path / f"{background}.mp4"))
        frames = 0
        while cap.read()[0]:
            frames += 1
        assert frames == int(np.floor(exp.sim.time_s + 1e-9)) + 2  # t = 0, one a second, the final state
    assert (pictures[0] == pictures[1]).all()  # the same drawing, whichever process makes it


def test_a_failing_video_process_names_its_error_and_discard_leaves_nothing(world, tmp_path):
    (tmp_path / "a_file").write_text("")
    exp = _mission(world, 30.0)  # 60 frames: more than the backlog the simulation may run ahead
    rec = ExplorationRecorder(exp, tmp_path / "a_file" / "bad.mp4", size_px=64)  # no folder can be made there
    exp.tick_hooks.append(rec)
    with pytest.raises(VideoError, match="a_file") as exc:
        explore(exp)
        rec.close()
    assert len(str(exc.value).splitlines()) == 1
    rec.discard()  # what the CLI does next: no second error
    assert not rec._proc.is_alive()
    exp = _mission(world, 3.0)
    rec = ExplorationRecorder(exp, tmp_path / "gone.mp4", size_px=64)
    exp.tick_hooks.append(rec)
    explore(exp)
    rec.discard()
    assert not rec._proc.is_alive()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


def test_bad_recorder_settings_are_refused_before_any_process_starts(world, tmp_path):
    exp = _mission(world, 3.0)
    with pytest.raises(ValueError, match="view must be one of"):
        ExplorationRecorder(exp, tmp_path / "v.mp4", view="sideways")
    with pytest.raises(ValueError, match="size_px"):
        ExplorationRecorder(exp, tmp_path / "v.mp4", size_px=8)
    assert list(tmp_path.iterdir()) == []


def test_walls_cast_shadows_towards_the_camera(world):
    d = posed(world)
    frames = []
    for shadows in (True, False):
        r = SceneRenderer(world.physics_model, extent(world), "track", 96, world.n_robots, SceneStyle(shadows=shadows))
        try:
            frames.append(r.render(d.qpos).astype(int))
        finally:
            r.close()
    darker = (frames[1] - frames[0]).sum(axis=-1) > 30
    assert darker.mean() > 0.02  # shadowed floor in view (the sun shines from the north-east)
    assert ((frames[0] - frames[1]).sum(axis=-1) > 30).mean() < 0.005  # and nothing got brighter
