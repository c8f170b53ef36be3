"""The classic selectors on hand-made views: frontiers, costs and teammates set by hand, straight-line path costs."""

from __future__ import annotations

import numpy as np
import pytest

from mjexplore.decision.selectors import InformationGain, MinPos, NearestFrontier, RandomFrontier, RobotView
from mjexplore.mapping.frontiers import Frontier
from mjexplore.maps.grid import GridMap

NAN2 = (np.nan, np.nan)


def view(centres, me=(0.0, 0.0), teammates=(), goals=(), gains=None, index=0) -> RobotView:
    """Robot ``index`` at ``me`` with teammates at ``teammates`` (their known goals ``goals``, NaN for none);
    frontiers at ``centres``; every path cost is the straight-line distance."""
    centres = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
    gains = np.full(len(centres), np.nan) if gains is None else np.asarray(gains, dtype=np.float64)
    frontiers = [Frontier(size=5, centroid_xy=tuple(c), centre_xy=tuple(c), centre_cell=(0, 0),
                          cells=np.zeros((1, 2), dtype=np.int64), info_gain_m2=float(g))
                 for c, g in zip(centres, gains)]
    positions = [tuple(me), *teammates]
    if index:
        positions[0], positions[index] = positions[index], positions[0]
    xy = np.array(positions, dtype=np.float64).reshape(-1, 2)
    goal_rows = [NAN2, *(goals or [NAN2] * len(teammates))]
    goal_xy = np.array(goal_rows, dtype=np.float64).reshape(-1, 2)

    def costs_from(p, max_cost_m=np.inf):
        costs = np.linalg.norm(centres - np.asarray(p, dtype=np.float64).reshape(-1, 2)[:, None, :], axis=-1).min(0)
        return np.where(costs <= max_cost_m, costs, np.inf)  # the search stops at the cap, as the runner's does

    def first_unbeaten(ps, order, own):
        theirs = costs_from(ps)[np.asarray(order)]
        unbeaten = np.flatnonzero(theirs >= np.asarray(own))
        return int(unbeaten[0]) if unbeaten.size else -1

    return RobotView(index=index, time_s=0.0, pose=np.array([*me, 0.0]), classes=np.zeros((4, 4), dtype=np.int8),
                     frame=GridMap(np.zeros((4, 4), dtype=bool), 1.0), frontiers=frontiers,
                     path_cost_m=costs_from(me), teammate_xy=xy, teammate_goal_xy=goal_xy, costs_from=costs_from,
                     first_unbeaten=first_unbeaten, max_range_m=25.0)


def selector(cls):
    s = cls()
    s.reset(2, np.random.default_rng(0))
    return s


def test_nearest_takes_the_cheapest_unclaimed_frontier_and_stays_without_one():
    v = view([(4, 0), (2, 0), (-3, 0)], teammates=[(10, 0)], goals=[(2.5, 0)])  # (2, 0) is a teammate's
    assert selector(NearestFrontier).choose(v).xy == (-3.0, 0.0)
    assert selector(NearestFrontier).choose(view([(4, 0), (2, 0)])).xy == (2.0, 0.0)
    assert selector(NearestFrontier).choose(view([])) is None


def test_minpos_leaves_the_frontier_a_teammate_is_nearer_to():
    # (2, 0) is mine by 2 m but the teammate at (3, 0) is 1 m away; (-5, 0) no one is nearer to.
    v = view([(2, 0), (-5, 0)], teammates=[(3, 0)])
    assert selector(NearestFrontier).choose(v).xy == (2.0, 0.0)
    assert selector(MinPos).choose(v).xy == (-5.0, 0.0)


def test_minpos_counts_ranks_when_every_frontier_is_beaten():
    # Both frontiers have a nearer teammate; (6, 0) has one (rank 1), (-6, 0) has two (rank 2).
    v = view([(-6, 0), (6, 0)], teammates=[(5, 0), (-5, 0), (-6.5, 0)])
    assert selector(NearestFrontier).choose(v).xy == (-6.0, 0.0)  # equal costs: the first
    assert selector(MinPos).choose(v).xy == (6.0, 0.0)


def test_minpos_is_nearest_without_teammates_heard_from():
    v = view([(3, 0), (1, 1)], teammates=[NAN2])
    assert selector(MinPos).choose(v).xy == selector(NearestFrontier).choose(v).xy == (1.0, 1.0)


def test_infogain_trades_gain_against_distance_and_spreads_from_teammates():
    near_small, far_large = (1, 0), (8, 0)
    assert selector(InformationGain).choose(view([near_small, far_large], gains=[1.0, 100.0])).xy == (8.0, 0.0)
    assert selector(InformationGain).choose(view([near_small, far_large], gains=[90.0, 100.0])).xy == (1.0, 0.0)
    # Equal gain and cost: the frontier farther from the teammate's goal wins.
    v = view([(0, 5), (0, -5)], gains=[10.0, 10.0], teammates=[(20, 20)], goals=[(0, 6)])
    assert selector(InformationGain).choose(v).xy == (0.0, -5.0)


def test_infogain_teammate_lead_leaves_what_a_teammate_is_nearer_to_by_path():
    from mjexplore.decision.selectors.infogain import InfoGainWeights

    # Equal gains; (2, 0) is 1 m nearer to me than (-3, 0), but the teammate at (3, 0) is 1 m from it.
    v = view([(2, 0), (-3, 0)], gains=[10.0, 10.0], teammates=[(3, 0)])
    plain = InformationGain(InfoGainWeights(coordination=0.0))
    lead = InformationGain(InfoGainWeights(coordination=0.0, teammate=4.0))
    assert plain.choose(v).xy == (2.0, 0.0)
    assert lead.choose(v).xy == (-3.0, 0.0)
    _, u_plain = plain.utilities(v)
    _, u_lead = lead.utilities(v)
    # The lead is (2 - 1) / 3 m on (2, 0), nothing on (-3, 0) (no teammate is nearer to it).
    np.testing.assert_allclose(u_plain - u_lead, [4.0 / 3.0, 0.0])
    # A teammate farther than my farthest frontier is nearer to none of them: the capped search sees no lead.
    far = view([(2, 0), (-3, 0)], gains=[10.0, 10.0], teammates=[(40, 0)])
    np.testing.assert_array_equal(plain.utilities(far)[1], lead.utilities(far)[1])
    # Without a teammate heard from, the term is silent.
    alone = view([(2, 0), (-3, 0)], gains=[10.0, 10.0], teammates=[NAN2])
    np.testing.assert_array_equal(plain.utilities(alone)[1], lead.utilities(alone)[1])


@pytest.mark.parametrize("cls", [NearestFrontier, MinPos, InformationGain, RandomFrontier])
def test_every_classic_selector_picks_an_open_frontier_of_the_view(cls):
    v = view([(1, 2), (-4, 1), (3, -3)], gains=[5.0, 7.0, 3.0], teammates=[(9, 9)], goals=[(1, 2.5)])
    goal = selector(cls).choose(v)
    assert goal is not None and goal.xy in {(-4.0, 1.0), (3.0, -3.0)}  # (1, 2) is claimed
    assert v.frontiers[goal.frontier].centre_xy == goal.xy


def test_the_oracle_weighs_the_area_a_frontier_truly_opens_and_needs_the_truth():
    """Two frontiers, each facing unknown space beyond a known wall row: to the robot both open 28 unknown
    cells, but the upper one truly opens a 4-cell closet and the lower one a 28-cell room. Information gain
    takes the nearer; its privileged twin takes the room."""
    import dataclasses

    from mjexplore.decision.selectors.infogain import OracleInformationGain
    from mjexplore.mapping.cells import FREE, OCCUPIED, UNKNOWN
    from mjexplore.policies.registry import make_selector

    frame = GridMap(np.zeros((9, 12), dtype=bool), 1.0)
    classes = np.full((9, 12), UNKNOWN, dtype=np.int8)
    classes[:, :5] = FREE
    classes[4, :] = OCCUPIED  # a known wall row between the halves, out to the map's edge
    free = classes == FREE
    free[0:4, 5] = True  # the closet
    free[5:9, 5:12] = True  # the room
    cells = [(2, 4), (6, 4)]
    centres = [frame.cell_to_world(r, c) for r, c in cells]
    me = (centres[0][0] - 1.0, centres[0][1])  # nearer the closet's frontier
    v = view(centres, me=me, gains=[28.0, 28.0])
    frontiers = [dataclasses.replace(f, centre_cell=rc) for f, rc in zip(v.frontiers, cells)]
    v = dataclasses.replace(v, classes=classes, frame=frame, frontiers=frontiers, max_range_m=25.0)
    assert selector(InformationGain).choose(v).frontier == 0
    oracle = make_selector("oracle:1,1,0.5")
    assert isinstance(oracle, OracleInformationGain) and oracle.privileged and not InformationGain.privileged
    oracle.reset(1, np.random.default_rng(0))
    with pytest.raises(RuntimeError, match="bind_truth"):
        oracle.choose(v)
    oracle.bind_truth(free)
    assert oracle.gains_m2(v, np.arange(2)).tolist() == [4.0, 28.0]
    assert oracle.choose(v).frontier == 1


def test_the_runner_binds_the_truth_of_a_privileged_selector():
    from mjexplore.maps.catalog import resolve_map
    from mjexplore.mission.runner import Exploration, ExploreConfig, explore
    from mjexplore.policies.registry import make_selector
    from mjexplore.world.builder import build_world

    world = build_world(resolve_map("tiny/four_rooms"), 2, seed=0)
    m = explore(Exploration(world, make_selector("oracle:1,2,2"), ExploreConfig(backend="event"), seed=0))
    assert m["completed"] and m["decisions"] > 0


def _with_map(v: RobotView, classes: np.ndarray) -> RobotView:
    import dataclasses

    return dataclasses.replace(v, classes=classes, frame=GridMap(np.zeros(classes.shape, dtype=bool), 1.0))


def test_wall_clearance_is_the_mean_distance_of_known_free_cells_to_known_walls():
    from mjexplore.decision.selectors.adaptive import wall_clearance_m
    from mjexplore.mapping.cells import FREE, OCCUPIED, UNKNOWN

    corridor = np.full((5, 9), OCCUPIED, dtype=np.int8)
    corridor[1:4, :] = FREE  # three free rows between two walls: 1, 2, 1 cells from a wall
    corridor[:, 8] = UNKNOWN
    v = _with_map(view([(1, 1)]), corridor)
    assert wall_clearance_m(v) == pytest.approx(4.0 / 3.0, rel=1e-3)
    hall = np.full((40, 40), FREE, dtype=np.int8)
    hall[0, :] = OCCUPIED
    assert wall_clearance_m(_with_map(v, hall)) > 10.0
    assert wall_clearance_m(_with_map(v, np.full((4, 4), UNKNOWN, dtype=np.int8))) == 0.0


def test_adaptive_is_minpos_in_narrow_space_and_information_gain_in_open_space():
    from mjexplore.decision.selectors.adaptive import AdaptivePlanner
    from mjexplore.decision.selectors.infogain import InfoGainWeights
    from mjexplore.errors import MjexploreError
    from mjexplore.mapping.cells import FREE, OCCUPIED
    from mjexplore.policies.registry import make_selector

    # MinPos leaves (2, 0) to the teammate beside it; information gain takes it for its gain.
    v = view([(2, 0), (-5, 0)], gains=[50.0, 10.0], teammates=[(3, 0)])
    narrow = np.full((5, 9), OCCUPIED, dtype=np.int8)
    narrow[1:4, :] = FREE
    open_ = np.full((40, 40), FREE, dtype=np.int8)
    adaptive = make_selector("adaptive:1.5")
    adaptive.reset(2, np.random.default_rng(0))
    assert adaptive.choose(_with_map(v, narrow)).xy == selector(MinPos).choose(v).xy == (-5.0, 0.0)
    tuned = InformationGain(InfoGainWeights(1.0, 2.0, 2.0))
    assert adaptive.choose(_with_map(v, open_)).xy == tuned.choose(v).xy == (2.0, 0.0)
    assert isinstance(adaptive, AdaptivePlanner) and adaptive.stateless and adaptive.uses_info_gain
    assert make_selector("adaptive:1,1,1,0.5").open.weights == InfoGainWeights(1.0, 1.0, 0.5)
    # The corridor's clearance is 4/3 m: under 1.5 m it is narrow, over 1.3 m it is not.
    edge = make_selector("adaptive:1.3")
    edge.reset(2, np.random.default_rng(0))
    assert edge.choose(_with_map(v, narrow)).xy == (2.0, 0.0)
    # With narrow=, information gain with those weights replaces MinPos in narrow space. Here the narrow weights
    # take (2, 0), where MinPos would not, and the open ones (coordination weighed 10 times) leave it to the teammate.
    both = make_selector("adaptive:1.5,1,0,10,narrow=1,2,2")
    both.reset(2, np.random.default_rng(0))
    assert both.choose(_with_map(v, narrow)).xy == (2.0, 0.0)
    assert both.choose(_with_map(v, open_)).xy == (-5.0, 0.0)
    assert both.narrow.weights == InfoGainWeights(1.0, 2.0, 2.0) and both.open.weights == InfoGainWeights(1.0, 0.0, 10.0)
    for bad in ("adaptive:", "adaptive:x", "adaptive:-1", "adaptive:1,2", "adaptive:1,narrow=", "adaptive:1,narrow=1,2",
                "adaptive:1,narrow=1,2,x"):
        with pytest.raises(MjexploreError, match="adaptive takes M"):
            make_selector(bad)
