"""Shared fixtures: tiny inline worlds, built once per test module where they are costly."""

import mjexplore  # noqa: F401  (MUJOCO_GL before mujoco)
import pytest

from mjexplore.maps import parse_ascii

# A 12 x 8 cell box: free interior x in [1, 11] m, y in [1, 7] m.
BOX = "\n".join(["#" * 12] + ["#" + "." * 10 + "#"] * 6 + ["#" * 12])

# Two rooms joined by a door at the bottom of the dividing wall.
TWO_ROOMS = """
############
#....#.....#
#....#.....#
#....#.....#
#....#.....#
#..........#
#..........#
############
"""


@pytest.fixture(scope="session")
def box_grid():
    return parse_ascii(BOX, name="box")


@pytest.fixture(scope="session")
def two_rooms_grid():
    return parse_ascii(TWO_ROOMS, name="two_rooms")


@pytest.fixture(scope="module")
def one_torch_thread():
    """Tiny convolutions run faster on one thread, and far faster when other work shares the CPU."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
