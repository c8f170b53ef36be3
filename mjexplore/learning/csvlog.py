"""CSV logs of resumable runs: rows appended as they come, trimmed back to the checkpoint on resume."""

from __future__ import annotations

import csv
import io
from collections.abc import Callable, Sequence
from pathlib import Path

from mjexplore.fileio import atomic_write_text


def append_rows(path: Path, rows: Sequence[dict], fields: Sequence[str]) -> None:
    """Append ``rows`` to ``path``, writing the header first if the file is new or empty."""
    with path.open("a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(fields))
        if f.tell() == 0:
            w.writeheader()
        w.writerows(rows)


def read_rows(path: Path) -> list[dict]:
    """The rows of ``path`` (none when it does not exist)."""
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def trim_rows(path: Path, keep: Callable[[list[dict]], list[dict]]) -> list[dict]:
    """Rewrite ``path`` atomically with ``keep(rows)`` (the rows a resumed run must not log again removed);
    an emptied log is deleted. Returns the rows kept."""
    if not path.exists():
        return []
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        fields = reader.fieldnames or []
        rows = keep(list(reader))
    if not rows:
        path.unlink()
        return rows
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\r\n")
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())
    return rows
