"""Stage 10, RL environments: Gymnasium, PettingZoo and dm_env views of a team exploration. Importing this module
registers the env ids."""

import gymnasium

from mjexplore.envs.team import TEAM_EXPLORE, EnvConfig, TeamExploreEnv, sample_mask
from mjexplore.envs.parallel import ParallelTeamExploreEnv as ParallelTeamExploreEnv  # PettingZoo view
from mjexplore.envs.dm import DmTeamExploreEnv  # dm_env view

ENV_ID = "mjexplore/TeamExplore-v0"
if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point="mjexplore.envs.team:TeamExploreEnv")

__all__ = ["DmTeamExploreEnv", "ENV_ID", "EnvConfig", "TEAM_EXPLORE", "ParallelTeamExploreEnv", "TeamExploreEnv", "sample_mask"]
