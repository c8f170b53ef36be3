"""Command-line flags generated from config dataclasses, so options are declared once (in the dataclass).

``add_dataclass_args(parser, LidarConfig, "lidar")`` adds ``--lidar-n-beams``, ``--lidar-max-range-m`` ...
with the dataclass defaults and field docstrings as help; ``dataclass_from_args(ns, LidarConfig, "lidar")``
builds the config back. Only scalar fields (int, float, str, bool) become flags.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import math
import typing
from typing import Any, TypeVar

T = TypeVar("T")
_SCALARS = (int, float, str, bool)


def _field_docs(cls: type) -> dict[str, str]:
    """Docstrings written under dataclass fields (the string literal after ``name: type = value``)."""
    try:
        tree = ast.parse(inspect.getsource(cls).lstrip())
    except (OSError, TypeError, SyntaxError):
        return {}
    docs: dict[str, str] = {}
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    for prev, node in zip(body, body[1:]):
        if (isinstance(prev, ast.AnnAssign) and isinstance(prev.target, ast.Name) and isinstance(node, ast.Expr)
                and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str)):
            docs[prev.target.id] = " ".join(node.value.value.split())
    return docs


def _scalar_fields(cls: type) -> list[tuple[dataclasses.Field, type]]:
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        tp = hints.get(f.name)
        if f.init and not f.name.startswith("_") and tp in _SCALARS:
            out.append((f, tp))
    return out


def _flag(prefix: str, name: str) -> str:
    return "--" + (f"{prefix}-" if prefix else "") + name.replace("_", "-")


def _dest(prefix: str, name: str) -> str:
    """The namespace attribute of a field; ``lidar-noise`` and ``lidar_noise`` name the same prefix."""
    return (f"{prefix.replace('-', '_')}_" if prefix else "") + name


def _parse_bool(text: str) -> bool:
    low = text.lower()
    if low in ("1", "true", "yes", "on"):
        return True
    if low in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true/false, got {text!r}")


def _float_type(cls: type, name: str):
    """The argparse type of float field ``name``: a NaN or infinity that ``cls`` refuses is refused while parsing.

    The dataclass's ``__post_init__`` is the one statement of what a field accepts (infinity means "never" for
    a few), so a non-finite value is tried on ``cls`` with its other fields at their defaults.
    """
    def parse(text: str) -> float:
        value = float(text)  # a ValueError here: argparse says "invalid float value"
        if not math.isfinite(value):
            try:
                cls(**{name: value})
            except ValueError as exc:
                raise argparse.ArgumentTypeError(str(exc)) from None
            except TypeError:  # fields without defaults: __post_init__ judges it once the config is built
                pass
        return value

    parse.__name__ = "float"
    return parse


def add_dataclass_args(parser: argparse.ArgumentParser, cls: type, prefix: str = "", title: str | None = None,
                       exclude: tuple[str, ...] = ()) -> None:
    """Add one flag per scalar field of ``cls`` (default None: keep the dataclass default).

    ``exclude`` names fields that the command exposes under a contract name of its own.
    """
    group = parser.add_argument_group(title or f"{cls.__name__} options")
    docs = _field_docs(cls)
    for f, tp in _scalar_fields(cls):
        if f.name in exclude:
            continue
        default = f.default if f.default is not dataclasses.MISSING else None
        parse = {bool: _parse_bool, float: _float_type(cls, f.name)}.get(tp, tp)
        group.add_argument(
            _flag(prefix, f.name), dest=_dest(prefix, f.name), type=parse,
            default=None, metavar=tp.__name__.upper(),
            # argparse %-formats help strings: a docstring's "13 %" must reach it as "13 %%".
            help=f"{docs.get(f.name, f.name.replace('_', ' '))} (default: {default})".replace("%", "%%"),
        )


def dataclass_from_args(ns: argparse.Namespace, cls: type[T], prefix: str = "", **overrides: Any) -> T:
    """Build ``cls`` from the flags that :func:`add_dataclass_args` added; unset flags keep defaults."""
    kwargs: dict[str, Any] = {}
    for f, _ in _scalar_fields(cls):
        value = getattr(ns, _dest(prefix, f.name), None)
        if value is not None:
            kwargs[f.name] = value
    kwargs.update(overrides)
    return cls(**kwargs)
