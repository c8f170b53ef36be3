"""The PettingZoo view: per-robot local observations under the comm model, masks, shared reward, API checker."""

import dataclasses

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from mjexplore.envs import EnvConfig, ParallelTeamExploreEnv, TeamExploreEnv
from mjexplore.envs.parallel import LOCAL_EXPLORE
from mjexplore.envs.team import InvalidActionError
from mjexplore.mapping import UNKNOWN
from mjexplore.decision.observation import FRONTIER_LAYER, N_MAP_LAYERS, build_observation

MAP = ("tiny/four_rooms",)


def links(**comm):
    """The env's default missions (limited links) with these comm fields changed."""
    return dataclasses.replace(LOCAL_EXPLORE, comm=dataclasses.replace(LOCAL_EXPLORE.comm, **comm))


def first_allowed(infos: dict, agents: list[str], k: int = 0) -> dict[str, int]:
    """Each agent's k-th allowed pixel (cycling)."""
    out = {}
    for a in agents:
        allowed = np.flatnonzero(infos[a]["action_mask"])
        out[a] = int(allowed[k % len(allowed)])
    return out


def test_parallel_api_test_passes():
    env = ParallelTeamExploreEnv(maps=MAP, robots=2, invalid_action="raise")  # it samples with infos' masks
    parallel_api_test(env, num_cycles=4)


def test_parallel_seed_test_passes():
    """PettingZoo's own check that a seed fixes observations, rewards and spaces' samples."""
    parallel_seed_test(lambda: ParallelTeamExploreEnv(EnvConfig(maps=("tiny/two_rooms",), robots=2, max_decisions=6)),
                       num_cycles=4)


def test_masks_are_int8_and_each_agents_space_samples_with_its_own():
    env = ParallelTeamExploreEnv(maps=MAP, robots=2, backend="kinematic", invalid_action="raise")
    _, infos = env.reset(seed=5)
    for agent in env.agents:
        env.action_space(agent).seed(1)
    for _ in range(2):
        actions = {}
        for agent in env.agents:
            mask = infos[agent]["action_mask"]
            assert mask.dtype == np.int8 and mask.shape == (100 * 100,) and set(np.unique(mask)) == {0, 1}
            actions[agent] = env.action_space(agent).sample(mask=mask)
            assert mask[actions[agent]] == 1
        _, _, _, _, infos = env.step(actions)
        if not env.agents:
            break


def test_defaults_are_limited_communication_and_spaces_per_agent():
    env = ParallelTeamExploreEnv(maps=MAP, robots=3)
    assert env.config.explore.comm.full is False and env.config.explore.comm.success_prob == 0.8
    assert env.possible_agents == ["robot_0", "robot_1", "robot_2"]
    assert env.observation_space("robot_1")["map"].shape == (7, 100, 100)
    assert env.action_space("robot_2").n == 100 * 100
    assert env.observation_space("robot_0") is not env.observation_space("robot_1")
    with pytest.raises(KeyError, match="unknown agent"):
        env.action_space("robot_3")
    with pytest.raises(TypeError):
        ParallelTeamExploreEnv(EnvConfig(), robots=2)


def test_without_communication_each_robot_sees_only_its_own_map():
    env = ParallelTeamExploreEnv(maps=MAP, robots=2, explore=links(success_prob=0.0))
    obs, infos = env.reset(seed=4)
    for step in range(3):
        exp = env.exp
        for i, agent in enumerate(env.possible_agents):
            classes = exp.maps[i].classes()
            # Its map holds only cells its own LiDAR observed: nothing arrived over the (dead) links.
            own_scans = (exp.seen_bits >> np.uint8(i)) & 1 == 1
            assert not ((classes != UNKNOWN) & ~own_scans).any()
            alone = build_observation(classes, exp.frame, exp.view(i).centres_xy,
                                      exp.sim.estimated_poses()[i : i + 1, :2])
            layers = obs[agent]["map"]
            assert np.array_equal(layers[:N_MAP_LAYERS], alone.layers[:N_MAP_LAYERS])
            assert np.array_equal(layers[N_MAP_LAYERS + i], alone.layers[N_MAP_LAYERS])
            assert obs[agent]["scale"][0] == pytest.approx(alone.scale_m_per_px)
            j = 1 - i
            assert not layers[N_MAP_LAYERS + j].any()  # never heard of its teammate
        assert not np.array_equal(obs["robot_0"]["map"][:N_MAP_LAYERS], obs["robot_1"]["map"][:N_MAP_LAYERS])
        obs, _, _, _, infos = env.step(first_allowed(infos, env.agents, k=step))
        if not env.agents:
            break
    # The team view (state) knows more than either robot alone.
    assert exp.team_map().known_mask.sum() > max(m.known_mask.sum() for m in exp.maps)


def test_with_full_communication_every_teammate_is_marked():
    env = ParallelTeamExploreEnv(maps=MAP, robots=3, explore=links(full=True))
    obs, infos = env.reset(seed=2)
    for step in range(2):
        for agent in env.agents:
            robot_layers = obs[agent]["map"][N_MAP_LAYERS:]
            assert (robot_layers.reshape(3, -1).sum(axis=1) == 1).all()
        obs, _, _, _, infos = env.step(first_allowed(infos, env.agents, k=step))
        if not env.agents:
            break
    assert np.isfinite(env.exp.known_xy).all()


def test_masks_allow_only_frontier_centres_of_the_robots_own_view():
    env = ParallelTeamExploreEnv(maps=MAP, robots=3, explore=links(success_prob=0.5))
    obs, infos = env.reset(seed=7)
    for step in range(3):
        for i, agent in enumerate(env.agents):
            s = obs[agent]["map"].shape[-1]
            frontier_px = set(np.flatnonzero(obs[agent]["map"][FRONTIER_LAYER].reshape(-1)).tolist())
            own_px = int(np.flatnonzero(obs[agent]["map"][N_MAP_LAYERS + i].reshape(-1))[0])
            allowed = set(np.flatnonzero(infos[agent]["action_mask"]).tolist())
            assert frontier_px <= allowed <= frontier_px | {own_px}
            assert (own_px in allowed) == (own_px in frontier_px or len(frontier_px) < 3)
            # The frontier layer is the robot's own view, not the team's.
            view_px = env.candidates[i].obs.pixel_of(env.exp.view(i).centres_xy)
            assert frontier_px == set((view_px[:, 0] * s + view_px[:, 1]).tolist())
        actions = first_allowed(infos, env.agents, k=step)
        obs, rewards, _, _, infos = env.step(actions)
        assert all(infos[a]["executed_action"] == actions[a] for a in actions)
        if not env.agents:
            break


def test_off_mask_action_raises_and_nearest_snaps():
    env = ParallelTeamExploreEnv(maps=MAP, robots=2, invalid_action="raise")
    _, infos = env.reset(seed=3)
    actions = first_allowed(infos, env.agents)
    actions["robot_1"] = int(np.flatnonzero(infos["robot_1"]["action_mask"] == 0)[0])
    with pytest.raises(InvalidActionError, match="robot 1: action pixel"):
        env.step(actions)
    with pytest.raises(InvalidActionError, match="missing"):
        env.step({"robot_0": actions["robot_0"]})
    snapping = ParallelTeamExploreEnv(maps=MAP, robots=2)  # the default snaps
    _, infos = snapping.reset(seed=3)
    _, _, _, _, after = snapping.step(actions)
    assert infos["robot_1"]["action_mask"][after["robot_1"]["executed_action"]]


def test_same_frontier_is_kept_by_both_robots_and_the_reward_is_shared():
    env = ParallelTeamExploreEnv(maps=MAP, robots=2, explore=links(full=True))
    _, infos = env.reset(seed=1)
    common = np.flatnonzero(infos["robot_0"]["action_mask"] & infos["robot_1"]["action_mask"])
    assert common.size
    pixel = int(common[0])
    _, rewards, _, _, infos = env.step({"robot_0": pixel, "robot_1": pixel})
    assert infos["robot_0"]["executed_action"] == infos["robot_1"]["executed_action"] == pixel
    assert rewards["robot_0"] == rewards["robot_1"]
    terms = infos["robot_0"]["reward_terms"]
    assert set(terms) == {"explored_m2", "overlap", "distance", "time", "decision"}
    assert rewards["robot_0"] == pytest.approx(sum(terms.values()))


def test_episode_ends_for_every_agent_together():
    env = ParallelTeamExploreEnv(maps=MAP, robots=2, backend="kinematic", max_decisions=2)
    _, infos = env.reset(seed=0)
    for _ in range(2):
        _, _, terminations, truncations, infos = env.step(first_allowed(infos, env.agents))
        ended = {a: terminations[a] or truncations[a] for a in terminations}
        assert len(set(ended.values())) == 1
        if not env.agents:
            break
    assert env.agents == [] and all(ended.values())
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_a_mission_that_ends_in_reset_ends_every_agent_at_the_first_step():
    env = ParallelTeamExploreEnv(maps=("tiny/two_rooms",), robots=2, backend="kinematic")
    _, infos = env.reset(seed=2)  # the first scans already meet the coverage goal
    assert env.exp.done and env.agents == env.possible_agents
    _, rewards, terminations, truncations, _ = env.step(first_allowed(infos, env.agents))
    assert all(terminations.values()) and not any(truncations.values()) and set(rewards.values()) == {0.0}
    assert env.agents == []


def test_parallel_env_is_deterministic_for_a_seed():
    def rollout(seed):
        env = ParallelTeamExploreEnv(maps=MAP, robots=2)
        obs, infos = env.reset(seed=seed)
        out = [(obs, None, env.state())]
        for step in range(3):
            obs, rewards, _, _, infos = env.step(first_allowed(infos, env.agents, k=-1 - step))
            out.append((obs, rewards, env.state()))
            if not env.agents:
                break
        return out

    a, b = rollout(9), rollout(9)
    assert len(a) == len(b)
    for (obs_a, rew_a, state_a), (obs_b, rew_b, state_b) in zip(a, b):
        assert rew_a == rew_b and np.array_equal(state_a, state_b)
        for agent in obs_a:
            assert np.array_equal(obs_a[agent]["map"], obs_b[agent]["map"])
            assert np.array_equal(obs_a[agent]["scale"], obs_b[agent]["scale"])


def test_state_is_the_team_view():
    config = EnvConfig(maps=MAP, robots=3, explore=links())
    env = ParallelTeamExploreEnv(config)
    env.reset(seed=6)
    state = env.state()
    assert state.shape == (7, 100, 100) and state.dtype == np.uint8 and env.state_space.contains(state)
    team_obs, _ = TeamExploreEnv(config).reset(seed=6)
    assert np.array_equal(state, team_obs["map"])
