import numpy as np
import pytest

from mjexplore.sim.lidar import LidarNoise, make_scan

from mjexplore.world.lidar import LidarConfig
from mjexplore.sim.physics import Simulation
from mjexplore.world.spawn import Pose2D
from mjexplore.world.builder import build_world


def box_ranges(x, y, yaw, angles, x0=1.0, x1=11.0, y0=1.0, y1=7.0):
    """Exact distances from (x, y) to the walls of an axis-aligned box, per beam."""
    a = yaw + angles
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (x1 - x) / c, np.where(c < 0, (x0 - x) / c, np.inf))
        ty = np.where(s > 0, (y1 - y) / s, np.where(s < 0, (y0 - y) / s, np.inf))
    return np.minimum(tx, ty)


@pytest.mark.parametrize("pose", [Pose2D(3.0, 3.0, 0.0), Pose2D(8.2, 5.1, 2.3), Pose2D(6.0, 2.0, -1.0)])
def test_ranges_match_a_known_box(box_grid, pose):
    world = build_world(box_grid, 1, poses=[pose])
    scan = Simulation(world).scans[0]
    expected = box_ranges(pose.x, pose.y, pose.yaw, world.lidar.angles_rad)
    assert scan.hit.all() and scan.valid.all()
    assert np.abs(scan.ranges_m - expected).max() < 1e-3
    assert scan.pose == pytest.approx(pose)
    end = scan.endpoints_world()
    on_wall = np.isclose(end[:, 0], 1) | np.isclose(end[:, 0], 11) | np.isclose(end[:, 1], 1) | np.isclose(end[:, 1], 7)
    assert on_wall.all()


def test_no_hit_is_a_max_range_return(box_grid):
    lidar = LidarConfig(n_beams=90, max_range_m=3.0)
    world = build_world(box_grid, 1, poses=[Pose2D(6.0, 3.0, 0.0)], lidar=lidar)
    scan = Simulation(world).scans[0]
    expected = box_ranges(6.0, 3.0, 0.0, lidar.angles_rad)
    far = expected > 3.0
    assert far.any() and (~far).any()
    assert not scan.hit[far].any() and np.allclose(scan.ranges_m[far], 3.0)
    assert scan.hit[~far].all() and np.allclose(scan.ranges_m[~far], expected[~far], atol=1e-3)


def test_teammates_do_not_block_the_scan_plane(box_grid):
    import mujoco

    world = build_world(box_grid, 2, poses=[Pose2D(3.0, 4.0, 0.0), Pose2D(5.0, 4.0, 0.0)])
    sim = Simulation(world)
    # The sweeps hide robot geoms from the rays; read the rangefinders against every geom instead, so that
    # the geometry itself is what is tested.
    d = mujoco.MjData(world.model)  # the world as built: both robots and their rings, nothing hidden
    d.qpos[:] = sim.data.qpos
    mujoco.mj_forward(world.model, d)
    ranges_m = d.sensordata[: world.lidar.n_beams]
    # Beam 0 points at robot 1, 2 m ahead: it passes above it and hits the far wall.
    assert ranges_m[0] == pytest.approx(8.0, abs=1e-3)


N = 200_000
CFG = LidarConfig(n_beams=N, max_range_m=25.0)


def _raw(value=10.0):
    return np.full(N, value)


def test_gaussian_range_noise_statistics():
    rng = np.random.default_rng(0)
    scan = make_scan(_raw(10.0), CFG, (0, 0, 0), 0.0, LidarNoise(range_sigma_m=0.05, range_sigma_frac=0.01), rng)
    err = scan.ranges_m.astype(np.float64) - 10.0
    assert abs(err.mean()) < 0.002
    assert err.std() == pytest.approx(0.05 + 0.01 * 10.0, rel=0.02)
    # Max-range "no return" beams stay exactly no-returns.
    scan = make_scan(_raw(-1.0), CFG, (0, 0, 0), 0.0, LidarNoise(range_sigma_m=0.05), rng)
    assert not scan.hit.any() and np.all(scan.ranges_m == 25.0)


def test_dropout_spurious_and_jitter_statistics():
    rng = np.random.default_rng(1)
    noise = LidarNoise(dropout_prob=0.2, spurious_prob=0.05, angle_sigma_rad=0.01)
    scan = make_scan(_raw(10.0), CFG, (0, 0, 0), 0.0, noise, rng)
    assert (~scan.valid).mean() == pytest.approx(0.2, abs=0.005)
    short = scan.ranges_m < 9.99
    assert short.mean() == pytest.approx(0.05, abs=0.003)
    assert scan.ranges_m[short].mean() == pytest.approx(5.0, abs=0.1)  # uniform in (0, true range)
    jitter = scan.angles_rad.astype(np.float64) - CFG.angles_rad
    assert jitter.std() == pytest.approx(0.01, rel=0.03)


def test_perfect_sensor_is_exact_and_noise_is_seeded():
    clean = make_scan(_raw(7.0), CFG, (0, 0, 0), 0.0, LidarNoise(), np.random.default_rng(0))
    assert np.all(clean.ranges_m == 7.0) and clean.valid.all()
    noise = LidarNoise(range_sigma_m=0.1, dropout_prob=0.1)
    a = make_scan(_raw(), CFG, (0, 0, 0), 0.0, noise, np.random.default_rng(5))
    b = make_scan(_raw(), CFG, (0, 0, 0), 0.0, noise, np.random.default_rng(5))
    assert np.array_equal(a.ranges_m, b.ranges_m) and np.array_equal(a.valid, b.valid)


def test_invalid_noise_settings_are_refused():
    with pytest.raises(ValueError, match="dropout_prob"):
        LidarNoise(dropout_prob=1.5)
    with pytest.raises(ValueError, match="range_sigma_m"):
        LidarNoise(range_sigma_m=-0.1)


def test_noise_never_invents_obstacles_at_range_or_in_the_sensor():
    rng = np.random.default_rng(2)
    near_range = make_scan(_raw(24.9), CFG, (0, 0, 0), 0.0, LidarNoise(range_sigma_m=0.5), rng)
    pushed_out = near_range.ranges_m >= 25.0
    assert pushed_out.any() and not near_range.hit[pushed_out].any()  # past the range: no return
    close = make_scan(_raw(0.06), CFG, (0, 0, 0), 0.0, LidarNoise(range_sigma_m=0.05), rng)
    assert not close.valid[close.ranges_m < 0.05].any()  # below the minimum range: dropped
