"""Gymnasium (and PettingZoo) views of a team exploration. Importing this module registers the env ids."""

import gymnasium

from mjexplore.envs.team import EnvConfig, TeamExploreEnv
from mjexplore.envs.parallel import ParallelTeamExploreEnv as ParallelTeamExploreEnv  # PettingZoo view

ENV_ID = "mjexplore/TeamExplore-v0"
if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="mjexplore.envs.team:TeamExploreEnv")

__all__ = ["ENV_ID", "EnvConfig", "TeamExploreEnv"]
