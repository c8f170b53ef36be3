"""Every planner by name: the classic selectors and the learned ones (which import torch only when made)."""

from __future__ import annotations

import math

from collections.abc import Callable

from mjexplore.decision.selectors import CLASSIC, GoalSelector
from mjexplore.errors import MjexploreError


def _learned(class_name: str, module: str = "planners") -> Callable[..., GoalSelector]:
    """A factory that imports the learned planners (and torch, slow to import) only when one is made."""

    def make(**kwargs) -> GoalSelector:
        import importlib

        try:
            planners = importlib.import_module(f"mjexplore.policies.{module}")
        except ModuleNotFoundError as exc:
            if exc.name != "torch":
                raise
            raise MjexploreError("the learned planners need PyTorch, which is not installed: "
                                 "pip install 'mjexplore[learn]'") from None
        return getattr(planners, class_name)(**kwargs)

    return make


_REGISTRY: dict[str, Callable[..., GoalSelector]] = dict(CLASSIC) | {
    "mrsac": _learned("MrSacPlanner"),  # a classic exploration does without torch
    "student": _learned("StudentPlanner"),
    "dmedrl": _learned("DmeDrlPlanner", "dmedrl"),
}
LEARNED = ("mrsac", "student", "dmedrl")
"""Planners that take a ``checkpoint`` (by default the shipped one for the team size)."""


def register(name: str, factory: Callable[..., GoalSelector]) -> None:
    """Make a selector available by name."""
    _REGISTRY[name] = factory


def planner_names() -> list[str]:
    return sorted(_REGISTRY)


def make_selector(name: str, **kwargs) -> GoalSelector:
    """The selector called ``name``; ``"student=PATH"`` / ``"mrsac=PATH"`` name a learned planner's checkpoint
    (how sweeps pass checkpoints: ``--planners nearest student=runs/s6/best.pt``); ``"infogain:G,D,C[,T]"`` is
    information gain with weights gain G, distance D, coordination C and teammate lead T (`InfoGainWeights`);
    ``"oracle:G,D,C[,T]"`` its privileged twin (`OracleInformationGain`: gains on the true map, a demonstrator only);
    ``"adaptive:M[,G,D,C[,T]][,narrow=G,D,C[,T]]"``
    `AdaptivePlanner`; ``"rollout:K,H[,G,D,C[,T]][,futures=F][,margin=S][,students]"`` `RolloutExpert`.

    Raises:
        MjexploreError: unknown name, listing the valid ones.
    """
    if name.startswith(("infogain:", "oracle:")):
        return _weighted_infogain(name)
    if name.startswith("rollout:"):
        return _rollout(name)
    if name.startswith("adaptive:"):
        return _adaptive(name)
    name, sep, checkpoint = name.partition("=")
    if sep:
        if name not in LEARNED:
            raise MjexploreError(f"planner {name!r} takes no checkpoint (only {', '.join(LEARNED)} do)")
        kwargs = {"checkpoint": checkpoint} | kwargs
    try:
        factory = _REGISTRY[name]
    except KeyError:
        raise MjexploreError(f"unknown planner {name!r}; valid planners: {', '.join(planner_names())}, and "
                             "infogain:G,D,C[,T], adaptive:M, rollout:K,H (parameterised)") from None
    return factory(**kwargs)


def _rollout(spec: str) -> GoalSelector:
    """``rollout:K,H`` or ``rollout:K,H,G,D,C[,T]``, optionally ending in ``,futures=F``, ``,margin=S``, ``,students``:
    `RolloutExpert` scoring the K best frontiers of information gain (weights G, D, C, T; default 1, 1, 0.5, 0) by H
    simulated seconds of the mission ahead (``end``: to its end), in the mission's own future or, with F, in F fresh
    ones (``fresh_draws``); another goal replaces the base's choice only when it gains S seconds (``margin_s``); with
    ``students`` the copies continue with DAgger's students (``by_students``)."""
    from mjexplore.decision.selectors.infogain import InfoGainWeights
    from mjexplore.decision.selectors.rollout import RolloutExpert

    try:
        texts = spec.partition(":")[2].split(",")
        flags: dict[str, str] = {}
        while texts and (texts[-1] == "students" or texts[-1].partition("=")[0] in ("futures", "margin")):
            key, _, value = texts.pop().partition("=")
            if key in flags:
                raise ValueError
            flags[key] = value
        futures = int(flags.get("futures", "0"))
        if "futures" in flags and futures < 1:
            raise ValueError
        values = [float("inf") if k == 1 and v == "end" else float(v) for k, v in enumerate(texts)]
        if len(values) not in (2, 5, 6) or values[0] != int(values[0]) or not all(map(math.isfinite, values[2:])) \
                or (texts[1] != "end" and not math.isfinite(values[1])):
            raise ValueError
        weights = InfoGainWeights(*values[2:]) if len(values) > 2 else InfoGainWeights()
        # RolloutExpert refuses a bad margin, and a margin or the students with a finite horizon (ValueError).
        return RolloutExpert(int(values[0]), values[1], weights, fresh_draws=futures, by_students="students" in flags,
                             margin_s=float(flags.get("margin", "0")))
    except (ValueError, OverflowError):
        raise MjexploreError(f"planner {spec!r}: rollout takes K,H (candidates, horizon in seconds or 'end') or "
                             "K,H,G,D,C[,T] (and information gain's weights), then optionally futures=F (F >= 1 fresh "
                             "futures), margin=S (seconds another goal must gain; horizon 'end') and students "
                             "(copies continue with DAgger's students; horizon 'end'), e.g. rollout:3,60 or "
                             "rollout:3,end,1,2,2,futures=3") from None


def _adaptive(spec: str) -> GoalSelector:
    """``adaptive:M``, ``adaptive:M,G,D,C[,T]``, either ending in ``,narrow=G,D,C[,T]``: `AdaptivePlanner`, below M
    metres of wall clearance MinPos (or, with ``narrow=``, information gain with those weights), else information
    gain with weights G, D, C, T (default 1, 2, 2)."""
    from mjexplore.decision.selectors.adaptive import AdaptivePlanner
    from mjexplore.decision.selectors.infogain import InfoGainWeights

    try:
        head, sep, narrow = spec.partition(":")[2].partition(",narrow=")
        values = _numbers(head, (1, 4, 5))
        return AdaptivePlanner(values[0], InfoGainWeights(*values[1:]) if len(values) > 1 else
                               InfoGainWeights(1.0, 2.0, 2.0),
                               InfoGainWeights(*_numbers(narrow, (3, 4))) if sep else None)
    except ValueError:
        raise MjexploreError(f"planner {spec!r}: adaptive takes M (wall clearance in metres, >= 0), optionally "
                             "information gain's weights, and optionally narrow=G,D,C[,T] (information gain in "
                             "narrow space instead of MinPos), e.g. adaptive:1.5, adaptive:1.5,1,2,2 or "
                             "adaptive:1.2,1,1,1,narrow=1,2,2") from None


def _weighted_infogain(spec: str) -> GoalSelector:
    """``infogain:G,D,C[,T]``, or ``oracle:G,D,C[,T]`` (its privileged twin, gains on the true map); T weighs the
    teammate-lead term (`InfoGainWeights.teammate`, default 0)."""
    from mjexplore.decision.selectors.infogain import InfoGainWeights, InformationGain, OracleInformationGain

    kind, _, weights = spec.partition(":")
    try:
        cls = OracleInformationGain if kind == "oracle" else InformationGain
        return cls(InfoGainWeights(*_numbers(weights, (3, 4))))
    except ValueError:
        raise MjexploreError(f"planner {spec!r}: {kind} weights are three or four numbers, "
                             f"gain,distance,coordination[,teammate] (e.g. {kind}:1,2,1)") from None


def _numbers(text: str, counts: tuple[int, ...]) -> list[float]:
    """Comma-separated finite numbers, as many as one of ``counts``; else ValueError."""
    values = [float(v) for v in text.split(",")]
    if len(values) not in counts or not all(map(math.isfinite, values)):
        raise ValueError(text)
    return values


__all__ = ["LEARNED", "make_selector", "planner_names", "register"]
