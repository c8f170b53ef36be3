"""Joining or starting a Ray cluster: shared by the sweep's Ray backend and the training's rollout actors."""

from __future__ import annotations

from mjexplore.errors import MjexploreError

RAY_MISSING = "the Ray backend needs ray: pip install 'mjexplore[ray]'"


def require_ray():
    """The ``ray`` module.

    Raises:
        MjexploreError: ray is not installed (the message says how to install it).
    """
    try:
        import ray
    except ImportError:
        raise MjexploreError(RAY_MISSING) from None
    return ray


def connect(ray, address: str | None, num_cpus: int) -> bool:
    """Join the cluster at ``address`` or start a local Ray with ``num_cpus``; True when this call started it."""
    if ray.is_initialized():
        return False  # the caller's own Ray session (e.g. a notebook, or tests sharing one instance)
    try:
        if address is None:
            ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = f"the Ray cluster at {address}" if address else "a local Ray"
        hint = "; start it with `ray start --head` on the head node" if address else ""
        raise MjexploreError(f"cannot reach {where}: {' '.join(str(exc).split())[:300]}{hint}") from None
    return True
