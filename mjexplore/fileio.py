"""Atomic file writes: a crash mid-write leaves the old file (or none), never a truncated one; file hashes."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _current_umask()
DEFAULT_FILE_MODE = 0o666 & ~_UMASK
"""The mode ``open(path, "w")`` would give a new file; temp files made with mkstemp (0600) get it too."""


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, DEFAULT_FILE_MODE)  # mkstemp makes 0600; give the file the mode open() would
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | Path, obj) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def atomic_write_png(path: str | Path, rgb) -> Path:
    """Write an (H, W, 3) uint8 RGB image as PNG."""
    import cv2

    ok, buf = cv2.imencode(".png", rgb[..., ::-1])
    if not ok:
        raise OSError(f"could not encode PNG for {path}")
    return atomic_write_bytes(path, buf.tobytes())


def refuse_nonempty_run_folder(out: Path, checkpoint: str, reusable: tuple[str, ...] = ()) -> None:
    """Refuse to start a run in a folder that holds anything but the ``reusable`` entries (e.g. a dataset that a
    fresh run continues to build): it would overwrite a run's checkpoints and logs.

    Raises:
        MjexploreError: the folder is a file, or not empty (the message says to resume it, when it holds
            ``checkpoint``, or to use another folder).
    """
    from mjexplore.errors import MjexploreError

    if not out.is_dir():
        if out.exists():
            raise MjexploreError(f"{out}: is a file, not a run folder; choose another --out folder")
        return
    held = sorted(p.name for p in out.iterdir() if p.name not in reusable)
    if not held:
        return
    shown = ", ".join(held[:4]) + (", ..." if len(held) > 4 else "")
    if (out / checkpoint).exists():
        raise MjexploreError(f"{out} holds a run ({shown}); pass --resume to continue it, or choose another "
                             "--out folder (or empty this one) to start afresh")
    raise MjexploreError(f"{out} is not empty ({shown}) and holds no {checkpoint} to resume; choose another --out "
                         "folder or empty this one")


def sha256_file(path: str | Path) -> str:
    """The SHA-256 of a file's bytes, read in blocks (checkpoints are megabytes)."""
    h = hashlib.sha256()
    with Path(path).open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
