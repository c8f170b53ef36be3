"""The gymnasium view: observation builder, action mask, reward terms, env checker."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from mjexplore.envs import ENV_ID, EnvConfig, TeamExploreEnv, sample_mask
from mjexplore.envs.team import InvalidActionError
from mjexplore.mapping import FREE, OCCUPIED, UNKNOWN
from mjexplore.maps.grid import GridMap
from mjexplore.decision.observation import FREE_LAYER, FRONTIER_LAYER, OBSTACLE_LAYER, UNKNOWN_LAYER, build_observation


def test_observation_crops_scales_and_pads_a_hand_made_map():
    classes = np.zeros((80, 120), np.int8)  # 0.25 m cells: 20 x 30 m
    classes[20:40, 10:90] = FREE  # known block: 20 rows x 80 cols
    classes[20, 10:90] = OCCUPIED  # a wall along its top
    frame = GridMap(np.zeros(classes.shape, bool), 0.25)
    x, y = frame.cell_to_world(30, 50)  # a robot in the middle of the block
    fx, fy = frame.cell_to_world(39, 89)  # a frontier at its corner
    obs = build_observation(classes, frame, np.array([[fx, fy]]), np.array([[x, y]]), size=100)
    assert obs.layers.shape == (5, 100, 100) and obs.layers.dtype == np.uint8
    assert set(np.unique(obs.layers)) <= {0, 1}
    # The long side (80 cells) becomes 100 px: 0.8 cells = 0.2 m per pixel; 20 rows -> 25 px, centred.
    assert obs.scale_m_per_px == pytest.approx(0.2)
    rows_with_known = np.flatnonzero((obs.layers[FREE_LAYER] | obs.layers[OBSTACLE_LAYER]).any(axis=1))
    assert rows_with_known.min() == 37 and rows_with_known.max() == 61  # (100 - 25) / 2 = 37
    # The 1-cell wall (0.8 cells per pixel) touches pixel rows 37 and 38, and nothing below.
    assert obs.layers[OBSTACLE_LAYER, 37].all() and not obs.layers[OBSTACLE_LAYER, 39:].any()
    # Exactly one class per pixel, unknown in the padding.
    classes_sum = obs.layers[UNKNOWN_LAYER] + obs.layers[FREE_LAYER] + obs.layers[OBSTACLE_LAYER]
    assert (classes_sum == 1).all() and obs.layers[UNKNOWN_LAYER, :37].all()
    assert obs.layers[FRONTIER_LAYER].sum() == 1 and obs.layers[4].sum() == 1
    # Pixels map back to the world within a pixel.
    assert np.allclose(obs.world_of(obs.robot_px)[0], (x, y), atol=0.2)
    assert tuple(obs.frontier_px[0]) == (61, 99)


def test_small_maps_are_scaled_up_without_losing_walls():
    classes = np.full((10, 10), FREE, np.int8)
    classes[0, :] = OCCUPIED
    frame = GridMap(np.zeros(classes.shape, bool), 0.25)
    obs = build_observation(classes, frame, np.zeros((0, 2)), np.array(frame.cell_to_world(5, 5)).reshape(1, 2))
    assert obs.scale_m_per_px == pytest.approx(0.025)
    assert obs.layers[OBSTACLE_LAYER, :10].all() and obs.layers[FREE_LAYER, 10:].all()


@pytest.fixture(scope="module")
def env():
    return TeamExploreEnv(EnvConfig(maps=("tiny/four_rooms",), robots=3, invalid_action="raise"))


def test_mask_only_allows_frontier_centres(env):
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    frontier_pixels = np.flatnonzero(obs["map"][FRONTIER_LAYER].reshape(-1))
    for i in range(3):
        allowed = np.flatnonzero(info["action_mask"][i])
        assert len(allowed) > 0
        assert set(allowed) <= set(frontier_pixels) | {int(np.flatnonzero(obs["map"][4 + i].reshape(-1))[0])}


def test_off_mask_action_is_a_clear_error(env):
    _, info = env.reset(seed=3)
    bad = int(np.flatnonzero(info["action_mask"][0] == 0)[0])
    good = [int(np.flatnonzero(info["action_mask"][i])[0]) for i in range(3)]
    with pytest.raises(InvalidActionError, match="robot 0: action pixel"):
        env.step([bad, good[1], good[2]])


def test_reward_terms_on_a_scripted_episode(env):
    obs, info = env.reset(seed=5)
    total, steps, done = 0.0, 0, False
    while not done:
        mask = info["action_mask"]
        action = [int(np.flatnonzero(mask[i])[i % mask[i].sum()]) for i in range(3)]
        obs, reward, terminated, truncated, info = env.step(action)
        terms = info["reward_terms"]
        assert set(terms) == {"explored_m2", "overlap", "distance", "time", "decision"}
        assert reward == pytest.approx(sum(terms.values()))
        assert terms["explored_m2"] >= 0 and terms["overlap"] <= 0 and terms["distance"] <= 0
        assert terms["time"] < 0 and terms["decision"] == -5.0
        assert len(set(info["executed_action"].tolist())) == 3 or info["frontiers"] < 3  # distinct goals
        assert info["scanned"].shape[0] == 3 and info["poses"].shape == (3, 3)
        total += reward
        steps += 1
        done = terminated or truncated
    assert terminated and info["termination_reason"] in ("coverage", "no_frontiers")
    m = env.metrics()
    assert m["decisions"] == steps and m["coverage"] >= 0.95


def test_env_is_deterministic_for_a_seed():
    def rollout(seed):
        e = TeamExploreEnv(EnvConfig(maps=("tiny/four_rooms",), robots=2))
        obs, info = e.reset(seed=seed)
        out = [obs["map"].copy()]
        for _ in range(2):
            mask = info["action_mask"]
            obs, r, term, trunc, info = e.step([int(np.flatnonzero(mask[i])[-1]) for i in range(2)])
            out.append((obs["map"].copy(), r))
            if term or trunc:
                break
        return out

    a, b = rollout(11), rollout(11)
    assert np.array_equal(a[0], b[0])
    assert all(np.array_equal(x[0], y[0]) and x[1] == y[1] for x, y in zip(a[1:], b[1:]))


def test_gymnasium_env_checker_passes_with_the_default_config():
    env = gymnasium.make(ENV_ID)  # with Gymnasium's passive checker, as a user gets it
    assert env.unwrapped.config == EnvConfig()
    check_env(env.unwrapped, skip_render_check=False)


def test_masks_are_int8_and_sample_allowed_actions(env):
    _, info = env.reset(seed=3)
    for mask in (info["action_mask"], env.action_mask()):
        assert mask.dtype == np.int8 and mask.shape == (3, 100 * 100) and set(np.unique(mask)) == {0, 1}
    assert np.array_equal(info["action_mask"], env.action_mask()) and env.action_mask() is not env.action_mask()
    rows = sample_mask(info["action_mask"])
    assert len(rows) == 3 and all(r.dtype == np.int8 and r.shape == (100 * 100,) for r in rows)
    env.action_space.seed(0)
    for _ in range(5):
        action = env.action_space.sample(mask=rows)
        assert all(info["action_mask"][i, a] == 1 for i, a in enumerate(action))
    env.step(action)  # a masked sample is a valid action even for invalid_action="raise"
    with pytest.raises(InvalidActionError, match=r"\(n, S\*S\) action mask, got shape \(10000,\)"):
        sample_mask(info["action_mask"][0])


def test_off_mask_actions_snap_to_an_allowed_pixel_by_default():
    env = TeamExploreEnv(EnvConfig(maps=("tiny/four_rooms",), robots=2, backend="kinematic"))
    _, info = env.reset(seed=3)
    bad = [int(np.flatnonzero(info["action_mask"][i] == 0)[0]) for i in range(2)]
    _, _, _, _, after = env.step(bad)
    assert all(info["action_mask"][i, a] == 1 for i, a in enumerate(after["executed_action"]))


def test_a_mission_that_ends_in_reset_is_reported_by_the_first_step():
    env = TeamExploreEnv(EnvConfig(maps=("tiny/two_rooms",), robots=2, backend="kinematic"))
    _, info = env.reset(seed=2)  # the first scans already meet the coverage goal
    assert env.exp.done and info["termination_reason"] == "coverage"
    _, reward, terminated, truncated, info = env.step([0, 0])
    assert terminated and not truncated and reward == 0.0 and env.metrics()["decisions"] == 0
    assert set(info["reward_terms"].values()) == {0.0} and info["scanned"].shape[0] == 2
    with pytest.raises(RuntimeError, match="call reset"):
        env.step([0, 0])


def test_policies_read_int8_masks_as_masks_not_bits():
    import torch

    from mjexplore.policies.networks import masked_policy, sample_masked

    allowed = torch.tensor([[0, 1, 0, 1]], dtype=torch.int8)
    logits = torch.tensor([[5.0, 0.0, 9.0, 1.0]])
    _, _, probs = masked_policy(logits, allowed)
    _, _, want = masked_policy(logits, allowed.bool())
    assert torch.equal(probs, want) and probs[0, [0, 2]].eq(0).all()
    assert sample_masked(logits, allowed, deterministic=True, generator=None).item() == 3


@pytest.mark.parametrize("shape", [(255, 223), (223, 255), (101, 37), (37, 101), (999, 7)])
def test_points_at_the_crop_edge_stay_on_the_map_not_the_padding(shape):
    classes = np.full(shape, FREE, np.int8)
    frame = GridMap(np.zeros(shape, bool), 0.25)
    corners = np.array([frame.cell_to_world(r, c) for r in (0, shape[0] - 1) for c in (0, shape[1] - 1)])
    obs = build_observation(classes, frame, corners, corners[:1])
    known = obs.layers[FREE_LAYER].astype(bool)
    assert known[obs.frontier_px[:, 0], obs.frontier_px[:, 1]].all()


def test_a_robot_whose_frontier_is_taken_is_not_sent_where_its_mask_forbids(env):
    _, info = env.reset(seed=3)
    frontiers = np.flatnonzero(info["action_mask"][0])
    assert len(frontiers) >= 2
    mask = env.candidates.mask
    mask[1, :] = False
    mask[1, frontiers[0]] = True  # robot 1 may only go where robot 0 goes first
    *_, info = env.step([frontiers[0], frontiers[0], int(np.flatnonzero(mask[2])[0])])
    executed = info["executed_action"]
    assert executed[0] == frontiers[0] and executed[1] not in set(frontiers[1:].tolist())


def _cands(n_robots, frontier_px, robot_px, size=10):
    from mjexplore.decision.candidates import Candidates

    mask = np.zeros((n_robots, size * size), dtype=bool)
    mask[:, frontier_px] = True
    if len(frontier_px) < n_robots:
        mask[np.arange(n_robots), robot_px] = True
    fxy = np.array([[float(p % size), float(p // size)] for p in frontier_px])
    return Candidates(None, fxy, mask, {p: k for k, p in enumerate(frontier_px)}, np.array(robot_px))


def test_no_more_robots_stay_than_there_are_robots_to_spare():
    from mjexplore.decision.candidates import assign_goals

    cand = _cands(3, frontier_px=[5, 95], robot_px=[0, 50, 99])
    goals, executed = assign_goals(np.array([0, 50, 99]), cand, 10)  # everyone asks to stay, 2 frontiers
    assert sum(g is None for g in goals) == 1 and sorted(executed[[g is not None for g in goals]]) == [5, 95]
    goals, executed = assign_goals(np.array([5, 50, 5]), cand, 10)  # one duplicate, one stay: one may stay
    assert executed.tolist() == [5, 50, 95] and goals[1] is None
    goals, executed = assign_goals(np.array([95, 5, 99]), cand, 10)  # distinct frontiers and a stay: as asked
    assert executed.tolist() == [95, 5, 99] and goals[2] is None


def test_a_student_does_not_stay_while_a_frontier_is_unclaimed():
    from mjexplore.policies.planners import StudentPlanner

    class View:
        teammate_goal_xy = np.array([[np.nan, np.nan], [3.0, 4.0]])

    assert StudentPlanner._unclaimed(View(), np.array([[3.0, 4.2], [10.0, 10.0]]))
    assert not StudentPlanner._unclaimed(View(), np.array([[3.0, 4.2]]))  # the one frontier is a teammate's
    assert not StudentPlanner._unclaimed(View(), np.zeros((0, 2)))


def test_learned_planners_keep_a_goal_only_while_it_is_a_frontier_they_may_go_to():
    from mjexplore.policies.planners import StudentPlanner, _still_frontier

    class Frontier:
        def __init__(self, xy):
            self.centre_xy = xy

    class View:
        frontiers = [Frontier((5.0, 5.0)), Frontier((9.0, 1.0))]
        teammate_goal_xy = np.array([[np.nan, np.nan], [9.2, 1.0]])

    assert _still_frontier(View(), (5.3, 5.2)) and not _still_frontier(View(), (7.0, 7.0))
    assert StudentPlanner._claimed_by_teammate(View(), np.array([9.0, 1.0]))  # a teammate heads there: release
    assert not StudentPlanner._claimed_by_teammate(View(), np.array([5.0, 5.0]))


@pytest.mark.parametrize("field, value", [("robots", True), ("robots", 0), ("robots", 2.0), ("max_decisions", 0),
                                          ("explore", {"backend": "event"}), ("backend", "warp"),
                                          ("overlap_weight", float("nan")), ("obs_size", 4)])
def test_env_config_refuses_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=f"EnvConfig.{field}"):
        EnvConfig(**{field: value})
