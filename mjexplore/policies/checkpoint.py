"""Checkpoint files: written atomically, read with ``torch.load(..., weights_only=True)``, checked on load."""

from __future__ import annotations

import contextlib
import io
import pickle
import warnings
from pathlib import Path

import torch

from mjexplore.errors import MjexploreError
from mjexplore.fileio import atomic_write_bytes
from mjexplore.policies.networks import Actor, ActorConfig

FORMAT = "mjexplore-mrsac-1"
STUDENT_FORMAT = "mjexplore-student-1"


def save_checkpoint(path: str | Path, payload: dict) -> Path:
    """``payload`` must hold only tensors, containers and plain values (what ``weights_only`` loads)."""
    buf = io.BytesIO()
    torch.save(payload, buf)
    return atomic_write_bytes(path, buf.getvalue())


def load_checkpoint(path: str | Path, fmt: str = FORMAT) -> dict:
    path = Path(path)
    if not path.is_file():
        raise MjexploreError(f"{path}: no such checkpoint")
    try:
        with warnings.catch_warnings():  # e.g. "Detected pickle protocol 4": noise before the one-line error
            warnings.simplefilter("ignore")
            payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many kinds on a corrupt or foreign file
        # Never torch's own message: it advises retrying with weights_only=False, which runs whatever code an
        # untrusted file holds.
        why = ("not a file of tensors and plain values, as mjexplore writes" if isinstance(exc, pickle.UnpicklingError)
               else f"corrupt or truncated: {type(exc).__name__}")
        raise MjexploreError(f"{path}: not a valid mjexplore checkpoint ({why})") from None
    if not isinstance(payload, dict) or payload.get("format") != fmt:
        raise MjexploreError(f"{path}: not a {fmt} checkpoint (format {payload.get('format')!r})"
                             if isinstance(payload, dict) else f"{path}: not an mjexplore checkpoint")
    return payload


@contextlib.contextmanager
def _contents_of(path: Path):
    """Reading a loaded checkpoint's parts: keys missing, a config or weights that do not fit the network
    (torch's many-line state-dict report) become one line naming the file."""
    try:
        yield
    except MjexploreError:
        raise
    except (KeyError, TypeError, ValueError, RuntimeError, AttributeError) as exc:
        raise MjexploreError(f"{path}: not a valid mjexplore checkpoint (its contents do not fit the network: "
                             f"{type(exc).__name__})") from None


def load_actor(path: str | Path, n_robots: int | None = None, actor_config: ActorConfig | None = None) -> Actor:
    """The trained actor of a checkpoint, in eval mode.

    Raises:
        MjexploreError: the checkpoint is for another team size or another network config.
    """
    payload = load_checkpoint(path)
    with _contents_of(path):
        saved = ActorConfig.from_dict(payload["actor_config"])
        if n_robots is not None and saved.n_robots != n_robots:
            raise MjexploreError(f"{path}: checkpoint was trained for {saved.n_robots} robots, not {n_robots}; "
                                 f"train one for {n_robots} or pick the matching checkpoint")
        if actor_config is not None and actor_config != saved:
            raise MjexploreError(f"{path}: checkpoint's network config {saved} differs from the requested {actor_config}")
        actor = Actor(saved)
        actor.load_state_dict(payload["actor"] if "actor" in payload else payload["sac"]["actor"])
    actor.eval()
    return actor


def load_students(path: str | Path, n_robots: int | None = None) -> list:
    """The students of a distillation checkpoint (``best.pt`` or ``checkpoint.pt``), one per robot, in eval mode.

    Raises:
        MjexploreError: not a student checkpoint, or distilled for another team size.
    """
    return students_from_payload(load_checkpoint(path, STUDENT_FORMAT), path, n_robots)


def students_from_payload(payload: dict, path: str | Path, n_robots: int | None = None) -> list:
    """The students of a loaded student checkpoint (see `load_students`)."""
    from mjexplore.policies.student import Student, StudentConfig

    with _contents_of(Path(path)):
        if n_robots is not None and payload["n_robots"] != n_robots:
            raise MjexploreError(f"{path}: students are for {payload['n_robots']} robots, not {n_robots}")
        cfg = StudentConfig.from_dict(payload["student_config"])
        if payload.get("shared"):  # one network for every robot, stored once
            (state,) = payload["students"]
            student = Student(cfg)
            student.load_state_dict(state)
            student.eval()
            return [student] * payload["n_robots"]
        students = []
        for state in payload["students"]:
            student = Student(cfg)
            student.load_state_dict(state)
            student.eval()
            students.append(student)
    return students
