"""Errors that the CLI turns into one clear line instead of a traceback."""

from __future__ import annotations

from pathlib import Path


class MjexploreError(Exception):
    """Base of every error caused by user input (files, options, impossible requests)."""


class MapError(MjexploreError, ValueError):
    """A map file or map array that cannot be used.

    The message names the file and, where known, the line: ``maps/x.map:7: row has 31 cells, expected 32``.
    """

    def __init__(self, problem: str, path: str | Path | None = None, line: int | None = None):
        where = ""
        if path is not None:
            where = f"{path}:{line}: " if line is not None else f"{path}: "
        super().__init__(f"{where}{problem}")
        self.path = None if path is None else Path(path)
        self.line = line
        self.problem = problem


class ConfigError(MjexploreError, ValueError):
    """A config field or option value out of its range, e.g. ``LidarNoise.range_sigma_m must be ..., got nan``."""


class ConfigKeyError(ConfigError):
    """A config value that cannot be used, with the ``key`` that holds it, so that a YAML loader can add file and
    line."""

    def __init__(self, key: str, problem: str, value: object):
        super().__init__(f"key {key!r} {problem}, got {value!r}")
        self.key, self.problem, self.value = key, problem, value


class WorldError(MjexploreError, ValueError):
    """A world that cannot be built as asked (e.g. more robots than fit)."""


class PhysicsError(MjexploreError, RuntimeError):
    """The simulation left the physically sensible regime (NaN, flipped robot, robot in a wall)."""


def error_line(exc: BaseException) -> str:
    """The one line the command line prints for a user error or an OS error (file not found, ...)."""
    if isinstance(exc, OSError) and not isinstance(exc, MjexploreError):
        return f"{exc.strerror or exc}: {exc.filename or ''}".rstrip(": ")
    return str(exc)
