"""Range checks of config fields and option values: the one home of the messages that name field and value.

Config dataclasses call the ``require_*`` forms in ``__post_init__`` with their field names; the command line
calls the value forms with a flag name. A failed check raises `ConfigError` (a ``ValueError``, and an
`MjexploreError` that the CLI prints as one line): ``LidarNoise.range_sigma_m must be a finite number >= 0,
got nan``. NaN passes no check, and infinity only where ``allow_inf`` says it means "never" or "unlimited":
a comparison such as ``value < 0`` lets both through, and one of them made a mission hang.
"""

from __future__ import annotations

import math
import numbers

from mjexplore.errors import ConfigError


def _shown(value: object) -> str:
    """Numbers as a user types them ('nan', 'inf', '0.1', '3'; numpy's repr would say np.float64(nan))."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return repr(value)
    return str(int(value)) if isinstance(value, numbers.Integral) else repr(float(value))


def _fail(label: str, expected: str, value: object) -> ConfigError:
    return ConfigError(f"{label} must be {expected}, got {_shown(value)}")


def _real(value: object, label: str, expected: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _fail(label, expected, value)
    return float(value)


def finite(value: object, label: str) -> float:
    """``value`` as a float; it must be a finite number."""
    x = _real(value, label, "a finite number")
    if not math.isfinite(x):
        raise _fail(label, "a finite number", value)
    return x


def positive(value: object, label: str, allow_inf: bool = False) -> float:
    """``value`` as a float; it must be > 0 (and finite unless ``allow_inf``)."""
    expected = "a number > 0 (inf allowed)" if allow_inf else "a finite number > 0"
    x = _real(value, label, expected)
    if not (x > 0 and (allow_inf or math.isfinite(x))):
        raise _fail(label, expected, value)
    return x


def nonnegative(value: object, label: str, allow_inf: bool = False) -> float:
    """``value`` as a float; it must be >= 0 (and finite unless ``allow_inf``)."""
    expected = "a number >= 0 (inf allowed)" if allow_inf else "a finite number >= 0"
    x = _real(value, label, expected)
    if not (x >= 0 and (allow_inf or math.isfinite(x))):
        raise _fail(label, expected, value)
    return x


def within(value: object, label: str, low: float, high: float, low_open: bool = False) -> float:
    """``value`` as a float in ``[low, high]`` (``(low, high]`` with ``low_open``)."""
    expected = f"a number in {'(' if low_open else '['}{low:g}, {high:g}]"
    x = _real(value, label, expected)
    if not ((x > low if low_open else x >= low) and x <= high):
        raise _fail(label, expected, value)
    return x


def probability(value: object, label: str) -> float:
    """``value`` as a float in [0, 1]."""
    return within(value, label, 0.0, 1.0)


def integer(value: object, label: str, minimum: int) -> int:
    """``value`` as an int; it must be an integer (not a bool, not 3.0) >= ``minimum``."""
    expected = f"an integer >= {minimum}"
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise _fail(label, expected, value)
    return int(value)


def _label(config: object, name: str) -> str:
    return f"{type(config).__name__}.{name}"


def require_finite(config: object, *names: str) -> None:
    """Each named field of ``config`` is a finite number."""
    for name in names:
        finite(getattr(config, name), _label(config, name))


def require_positive(config: object, *names: str, allow_inf: bool = False) -> None:
    """Each named field is > 0 (and finite unless ``allow_inf``)."""
    for name in names:
        positive(getattr(config, name), _label(config, name), allow_inf)


def require_nonnegative(config: object, *names: str, allow_inf: bool = False) -> None:
    """Each named field is >= 0 (and finite unless ``allow_inf``)."""
    for name in names:
        nonnegative(getattr(config, name), _label(config, name), allow_inf)


def require_prob(config: object, *names: str) -> None:
    """Each named field is a probability in [0, 1]."""
    for name in names:
        probability(getattr(config, name), _label(config, name))


def require_within(config: object, name: str, low: float, high: float, low_open: bool = False) -> None:
    """The named field is in ``[low, high]`` (``(low, high]`` with ``low_open``)."""
    within(getattr(config, name), _label(config, name), low, high, low_open)


def require_int(config: object, *names: str, minimum: int) -> None:
    """Each named field is an integer >= ``minimum``."""
    for name in names:
        integer(getattr(config, name), _label(config, name), minimum)
