"""Map files -> `GridMap`: Moving AI ``.map``, ROS map_server ``.yaml``, plain images and ASCII text.

Every bad input raises `MapError` with one line naming the file, the line where it helps, and the problem, so the
CLI can print it instead of a traceback. Parsing is vectorised (a byte lookup table over the whole grid), so a
512x512 Moving AI map loads in a few milliseconds.
"""

from __future__ import annotations

import math
import numbers
import struct
import zlib
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

import cv2
import numpy as np
import yaml

from mjexplore.errors import MapError
from mjexplore.maps.grid import MAX_CELLS, MAX_SIDE, GridMap

if TYPE_CHECKING:
    from mjexplore.maps.mesh import MeshSliceConfig


MOVING_AI_SUFFIXES = (".map",)
ROS_YAML_SUFFIXES = (".yaml", ".yml")
IMAGE_SUFFIXES = (".png", ".pgm", ".bmp", ".jpg", ".jpeg")
ASCII_SUFFIXES = (".txt", ".ascii")
MESH_SUFFIXES = (".obj", ".stl", ".glb", ".gltf", ".ply")
SUPPORTED_SUFFIXES = MOVING_AI_SUFFIXES + ROS_YAML_SUFFIXES + IMAGE_SUFFIXES + ASCII_SUFFIXES + MESH_SUFFIXES

MOVING_AI_FREE = ".GS"
MOVING_AI_BLOCKED = "@OTW"
ASCII_FREE = "."
ASCII_WALL = "#"

ROS_MODES = ("trinary", "scale", "raw")
_MAX_HEADER_LINES = 64
_HEADER_KEYS = ("type", "height", "width")


def _lookup_table(free: str, blocked: str) -> np.ndarray:
    """(256,) int8 table from a character code to 0 (free), 1 (blocked) or -1 (not allowed)."""
    table = np.full(256, -1, dtype=np.int8)
    table[[ord(c) for c in free]] = 0
    table[[ord(c) for c in blocked]] = 1
    table.setflags(write=False)
    return table


_MOVING_AI_TABLE = _lookup_table(MOVING_AI_FREE, MOVING_AI_BLOCKED)
_ASCII_TABLE = _lookup_table(ASCII_FREE, ASCII_WALL)


def load_map(path: str | Path, cell_size_m: float | None = None, close_boundary: bool = True,
             mesh: MeshSliceConfig | None = None) -> GridMap:
    """Load a map file, choosing the format by its suffix.

    Args:
        path: a ``.map`` (Moving AI), ``.yaml``/``.yml`` (ROS map_server), ``.png``/``.pgm``/``.bmp``/``.jpg``
            (plain image: dark = wall), ``.txt``/``.ascii`` (``#`` wall, ``.`` free) or building mesh
            ``.obj``/``.stl``/``.glb``/``.gltf``/``.ply`` (sliced at the LiDAR's height: `mjexplore.maps.mesh`) file.
        cell_size_m: metres per cell; default 1.0, the ``resolution`` of a ROS YAML, or 0.25 for a mesh.
        close_boundary: add a wall ring when the boundary has a free cell, so that robots and rays can never
            leave the world (world coordinates of the file's cells are kept).
        mesh: how a mesh is sliced (default `MeshSliceConfig()`); ignored for other formats.

    Returns:
        The map, named after the file stem.

    Raises:
        MapError: the file is missing, unreadable, malformed, too large or has no free cell.
    """
    path = Path(path)
    if cell_size_m is not None:
        _check_cell_size(cell_size_m, path)
    if not path.is_file():
        raise MapError("no such map file" if not path.exists() else "not a regular file", path)
    suffix = path.suffix.lower()
    if suffix in MOVING_AI_SUFFIXES:
        grid = _load_moving_ai(path, cell_size_m)
    elif suffix in ROS_YAML_SUFFIXES:
        grid = _load_ros_yaml(path, cell_size_m)
    elif suffix in IMAGE_SUFFIXES:
        grid = _load_image(path, cell_size_m)
    elif suffix in ASCII_SUFFIXES:
        grid = parse_ascii(_read_text(path), path.stem, 1.0 if cell_size_m is None else cell_size_m, path)
    elif suffix in MESH_SUFFIXES:
        from mjexplore.maps.mesh import MeshSliceConfig, load_mesh_map  # trimesh only when a mesh is read

        grid = load_mesh_map(path, cell_size_m, MeshSliceConfig() if mesh is None else mesh)
    else:
        raise MapError(f"unknown map suffix {suffix or '(none)'!r}; supported: {', '.join(SUPPORTED_SUFFIXES)}", path)
    return grid.closed() if close_boundary else grid


def parse_ascii(
    text: str, name: str = "", cell_size_m: float = 1.0, source: str | Path | None = None
) -> GridMap:
    """Build a map from ASCII art: ``#`` is wall, ``.`` is free.

    Only these two characters are allowed (a space is an error, not free space: a ragged line or a stray tab
    would otherwise open a hole in a wall unnoticed). Blank lines before and after the grid, CRLF endings and
    an indentation shared by all rows (as in an indented triple-quoted test fixture) are ignored. The boundary
    is returned as written; `load_map` closes it.

    Args:
        text: the rows, top row first.
        name: label of the map.
        cell_size_m: metres per cell.
        source: file named in error messages (default: ``name``).

    Raises:
        MapError: unknown character (with line and column), rows of unequal width, no rows, no free cell.
    """
    where = source if source is not None else (name or None)
    _check_cell_size(cell_size_m, where)
    lines = [line.rstrip("\r") for line in text.split("\n")]
    first = next((i for i, line in enumerate(lines) if line.strip()), None)
    if first is None:
        raise MapError("map text has no rows", where)
    last = max(i for i, line in enumerate(lines) if line.strip())
    rows = lines[first : last + 1]
    indent = min(len(row) - len(row.lstrip(" ")) for row in rows if row.strip())
    rows = [row[indent:] for row in rows]
    _check_side_lengths(len(rows), len(rows[0]), where)
    _check_row_widths([len(row) for row in rows], len(rows[0]), first + 1, where)
    codes = np.frombuffer("".join(rows).encode("utf-32-le"), dtype=np.uint32).reshape(len(rows), len(rows[0]))
    kind = np.where(codes < 256, _ASCII_TABLE[np.minimum(codes, 255)], -1)
    if (kind < 0).any():
        row, col = np.argwhere(kind < 0)[0]
        char = chr(int(codes[row, col]))
        raise MapError(
            f"unknown character {char!r} in column {indent + col + 1}; only '#' (wall) and '.' (free) are allowed",
            where,
            first + 1 + int(row),
        )
    return _finish(kind == 1, cell_size_m, (0.0, 0.0), name, where)


def parse_moving_ai(data: bytes, name: str = "", cell_size_m: float = 1.0, source: str | Path | None = None) -> GridMap:
    """Build a map from the bytes of a Moving AI ``.map`` file.

    Header lines ``type`` (read, not checked), ``height H``, ``width W`` may come in any order before the ``map``
    line, and are checked against `MAX_SIDE` and `MAX_CELLS` before any row is looked at; then exactly
    H rows of W characters follow (``.``, ``G``, ``S`` passable; ``@``, ``O``, ``T``, ``W`` blocked). CRLF endings,
    a missing final newline and trailing blank lines are accepted.

    Raises:
        MapError: bad or missing header, wrong row count or width, unknown character, too large, no free cell.
    """
    where = source if source is not None else (name or None)
    _check_cell_size(cell_size_m, where)
    lines = data.split(b"\n")
    height, width, n_header = _parse_moving_ai_header(lines, where)
    body = [line[:-1] if line.endswith(b"\r") else line for line in lines[n_header:]]
    while body and not body[-1].strip():
        body.pop()
    if len(body) < height:
        raise MapError(f"expected {height} rows after 'map', found {len(body)}", where, n_header + len(body))
    if len(body) > height:
        raise MapError(
            f"extra row after the {height} rows of the grid (header says height {height})", where, n_header + height + 1
        )
    _check_row_widths([len(row) for row in body], width, n_header + 1, where)
    codes = np.frombuffer(b"".join(body), dtype=np.uint8).reshape(height, width)
    kind = _MOVING_AI_TABLE[codes]
    if (kind < 0).any():
        row, col = np.argwhere(kind < 0)[0]
        byte = int(codes[row, col])
        char = repr(chr(byte)) if byte < 128 else f"byte 0x{byte:02x}"
        raise MapError(
            f"unknown character {char} in column {col + 1}; passable are {MOVING_AI_FREE!r}, "
            f"blocked are {MOVING_AI_BLOCKED!r}",
            where,
            n_header + 1 + int(row),
        )
    return _finish(kind == 1, cell_size_m, (0.0, 0.0), name, where)


def _parse_moving_ai_header(lines: list[bytes], where: str | Path | None) -> tuple[int, int, int]:
    """(height, width, number of lines up to and including ``map``), checked against the size limits."""
    values: dict[str, int | str] = {}
    for index, raw in enumerate(lines[:_MAX_HEADER_LINES]):
        line_no = index + 1
        try:
            line = raw.decode("ascii").strip()
        except UnicodeDecodeError:
            raise MapError("header line is not ASCII text", where, line_no) from None
        if not line:
            continue
        key, _, value = line.partition(" ")
        key = key.lower()
        value = value.strip()
        if key == "map" and not value:
            for needed in ("height", "width"):
                if needed not in values:
                    raise MapError(f"header has no '{needed}' line before 'map'", where, line_no)
            height, width = int(values["height"]), int(values["width"])
            _check_side_lengths(height, width, where, line_no)
            return height, width, line_no
        if key not in _HEADER_KEYS:
            if set(line) <= set(MOVING_AI_FREE + MOVING_AI_BLOCKED):
                raise MapError("missing 'map' line between the header and the grid", where, line_no)
            expected = "expected 'type', 'height', 'width' or 'map'"
            raise MapError(f"unknown header line {_shorten(line)!r}; {expected}", where, line_no)
        if key in values:
            raise MapError(f"header repeats '{key}'", where, line_no)
        if key == "type":
            values[key] = value
            continue
        try:
            number = int(value)
        except ValueError:
            number = 0
        if number < 1:
            raise MapError(f"{key} must be a positive integer, got {_shorten(value)!r}", where, line_no)
        if number > MAX_SIDE:
            raise MapError(f"{key} {number} is too large (at most {MAX_SIDE} cells per side)", where, line_no)
        values[key] = number
    if len(lines) > _MAX_HEADER_LINES:
        raise MapError(f"no 'map' line within the first {_MAX_HEADER_LINES} lines", where)
    raise MapError("missing 'map' line: the file ends in the header", where)


def _load_moving_ai(path: Path, cell_size_m: float | None) -> GridMap:
    with _open(path) as f:
        head = f.read(4096)
        lines = head.split(b"\n")
        height, width, n_header = _parse_moving_ai_header(lines[:-1] if len(head) == 4096 else lines, path)
        # The header is checked, so the file may be read: refuse one far longer than its grid before reading it.
        limit = height * (width + 2) + 65536
        header_bytes = sum(len(line) + 1 for line in lines[:n_header])
        if path.stat().st_size - header_bytes > limit:
            raise MapError(f"file is far longer than the {height} x {width} grid its header announces", path)
        data = head + f.read()
    return parse_moving_ai(data, path.stem, 1.0 if cell_size_m is None else cell_size_m, path)


def _load_ros_yaml(path: Path, cell_size_m: float | None) -> GridMap:
    """ROS map_server map: an image plus its YAML metadata, read as map_server (ROS 1) and Nav2's map_server read it.

    A pixel's grey level ``v`` is the mean of its channels; the cell's occupancy is ``p = (255 - v) / 255``
    (``v / 255`` when ``negate``); it is occupied if ``p > occupied_thresh``, free if ``p < free_thresh`` and
    unknown otherwise (defaults 0.65 and 0.196). Unknown cells count as walls: this is ground truth, which must be
    closed, and a robot must never be sent into space the map does not vouch for. ``mode``: ``trinary`` (default)
    as above, with an image's alpha channel averaged into ``v`` like a colour channel (both map_servers keep
    that old rule: an opaque 205 grey comes out free, a transparent white unknown); ``scale`` leaves alpha out of
    ``v`` and makes every pixel that is not opaque unknown (Nav2's rule), and, having no use for partial
    occupancy, walls everything between the thresholds; ``raw`` reads ``v`` (rounded) as an occupancy percent,
    ``p = v / 100``, with ``negate`` ignored (Nav2; ROS 1 applied it) and values above 100 (255) unknown, and
    compares it with the same thresholds. ``origin`` is the world pose (x, y, yaw) of the lower-left pixel's
    lower-left corner; a yaw other than 0 is refused (most of ROS ignores it, and a rotated map would put the
    walls off the grid axes that every stage here is aligned with): rotate the image instead.
    """
    text = _read_text(path)
    try:
        meta = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        problem = getattr(err, "problem", None) or "syntax error"
        raise MapError(f"not valid YAML: {problem}", path, None if mark is None else mark.line + 1) from None
    if not isinstance(meta, dict):
        raise MapError("ROS map YAML must be a mapping with keys image, resolution and origin", path)
    missing = [key for key in ("image", "resolution", "origin") if key not in meta]
    if missing:
        raise MapError(f"ROS map YAML lacks key(s) {', '.join(missing)}", path)

    def fail(key: str, problem: str) -> MapError:
        return MapError(problem, path, _yaml_key_line(text, key))

    image = meta["image"]
    if not isinstance(image, str) or not image:
        raise fail("image", f"'image' must be a file name, got {image!r}")
    resolution = real_or_none(meta["resolution"])
    if resolution is None or not (math.isfinite(resolution) and resolution > 0):
        raise fail("resolution", f"'resolution' must be a positive number of metres, got {meta['resolution']!r}")
    origin = meta["origin"]
    if (not isinstance(origin, (list, tuple)) or len(origin) != 3
            or any(real_or_none(v) is None or not math.isfinite(real_or_none(v)) for v in origin)):  # type: ignore
        raise fail("origin", f"'origin' must be [x, y, yaw] finite numbers, got {origin!r}")
    if abs(real_or_none(origin[2])) > 1e-9:  # type: ignore[arg-type]
        raise fail("origin", f"origin yaw {origin[2]} is not supported: rotate the image instead and set yaw to 0")
    negate = meta.get("negate", 0)
    if negate not in (0, 1):  # True/False compare equal to 1/0
        raise fail("negate", f"'negate' must be 0 or 1, got {negate!r}")
    thresholds = {}
    for key, default in (("occupied_thresh", 0.65), ("free_thresh", 0.196)):
        value = real_or_none(meta.get(key, default))
        if value is None or not 0.0 <= value <= 1.0:
            raise fail(key, f"'{key}' must be a number in [0, 1], got {meta.get(key)!r}")
        thresholds[key] = value
    if thresholds["free_thresh"] > thresholds["occupied_thresh"]:
        raise fail("free_thresh", "'free_thresh' must not exceed 'occupied_thresh'")
    mode = meta.get("mode", "trinary")
    if mode not in ROS_MODES:
        raise fail("mode", f"'mode' must be one of {', '.join(ROS_MODES)}, got {mode!r}")

    image_path = path.parent / image
    if not image_path.is_file():
        raise fail("image", f"image file {str(image_path)!r} named by 'image' does not exist")
    pixels = _read_image(image_path)
    gray, alpha = _gray_and_alpha(pixels, image_path, mode == "raw")
    if mode == "trinary" and alpha is not None:
        gray = (3.0 * gray + alpha) / 4.0  # map_server's mean over all four channels
    if mode == "raw":
        gray = np.floor(gray + 0.5)  # Nav2 rounds the mean to a whole percent
        p = gray / 100.0
        unknown = gray > 100
    else:
        p = gray / 255.0 if negate else (255.0 - gray) / 255.0
        unknown = np.zeros(gray.shape, dtype=bool) if alpha is None or mode != "scale" else alpha < 255
    free = (p < thresholds["free_thresh"]) & ~unknown
    cell = resolution if cell_size_m is None else cell_size_m
    origin_xy = (float(origin[0]), float(origin[1]))
    return _finish(~free, cell, origin_xy, path.stem, image_path)


def ros_yaml_resolution_m(path: str | Path) -> float | None:
    """The ``resolution`` a ROS map YAML declares, or None for a file that is not one or declares none usable
    (`load_map` reports what is wrong with it); lets a caller say when a cell size it passes overrides it."""
    path = Path(path)
    if path.suffix.lower() not in ROS_YAML_SUFFIXES:
        return None
    try:
        meta = yaml.safe_load(_read_text(path))
    except (MapError, yaml.YAMLError):
        return None
    value = real_or_none(meta.get("resolution")) if isinstance(meta, dict) else None
    return value if value is not None and math.isfinite(value) and value > 0 else None


def _load_image(path: Path, cell_size_m: float | None) -> GridMap:
    """Plain picture: pixels darker than mid-grey are walls; transparent pixels are walls too (not known free)."""
    gray, alpha = _gray_and_alpha(_read_image(path), path, False)
    free = gray >= 128
    if alpha is not None:
        free &= alpha >= 128
    return _finish(~free, 1.0 if cell_size_m is None else cell_size_m, (0.0, 0.0), path.stem, path)


def _read_image(path: Path) -> np.ndarray:
    """Decoded pixels as stored (grey, BGR or BGRA; 8 or 16 bit), refusing oversized images."""
    data = _read_bytes(path)
    size = _image_header_size(data)
    if size is not None:
        _check_side_lengths(size[0], size[1], path)
    pixels = _decode_quietly(data)
    if pixels is None or pixels.ndim not in (2, 3) or pixels.size == 0:
        raise MapError("cannot decode image (unsupported or corrupt file)", path)
    _check_side_lengths(pixels.shape[0], pixels.shape[1], path)
    return pixels


def _decode_quietly(data: bytes) -> np.ndarray | None:
    """``cv2.imdecode``, or None, without OpenCV's own ``[ERROR:...]`` lines on stderr: the MapError says it."""
    if not data:
        return None  # imdecode asserts on an empty buffer
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        return cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error:
        return None
    finally:
        cv2.utils.logging.setLogLevel(level)


def _gray_and_alpha(pixels: np.ndarray, path: Path, raw: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """(H, W) float32 grey level in 0..255 (mean of the colour channels, as map_server does) and alpha or None."""
    if pixels.dtype == np.uint16:
        if raw:
            raise MapError("mode 'raw' needs an 8-bit image, got 16-bit", path)
        pixels = pixels.astype(np.float32) / 257.0
    elif pixels.dtype != np.uint8:
        raise MapError(f"unsupported pixel type {pixels.dtype}", path)
    if pixels.ndim == 2:
        return pixels.astype(np.float32), None
    channels = pixels.shape[2]
    if channels == 1:
        return pixels[:, :, 0].astype(np.float32), None
    alpha = pixels[:, :, 3].astype(np.float32) if channels == 4 else None
    colour = pixels[:, :, : min(channels, 3)]
    return colour.mean(axis=2, dtype=np.float32), alpha


def _image_header_size(data: bytes) -> tuple[int, int] | None:
    """(height, width) read from a PNG, BMP or binary PGM header without decoding, else None.

    A header that is not sound (a PNG header chunk failing its CRC, a BMP of unknown header size) gives None:
    its size would be noise, and the decoder then calls the file corrupt.
    """
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        if len(data) < 33 or data[12:16] != b"IHDR" or zlib.crc32(data[12:29]) != struct.unpack(">I", data[29:33])[0]:
            return None
        width, height = struct.unpack(">II", data[16:24])
        return height, width
    if data[:2] == b"BM" and len(data) >= 26:
        (header_size,) = struct.unpack("<I", data[14:18])
        if header_size == 12:  # OS/2 BITMAPCOREHEADER: 16-bit sides
            width, height = struct.unpack("<HH", data[18:22])
        elif header_size in (40, 52, 56, 64, 108, 124):
            width, height = struct.unpack("<ii", data[18:26])
        else:
            return None
        return abs(height), abs(width)
    if data[:2] in (b"P2", b"P5"):
        tokens = []
        for line in data[2:256].split(b"\n"):
            tokens += line.split(b"#")[0].split()
            if len(tokens) >= 2:
                try:
                    return int(tokens[1]), int(tokens[0])
                except ValueError:
                    return None
    return None


def _finish(
    occupied: np.ndarray,
    cell_size_m: float,
    origin_xy_m: tuple[float, float],
    name: str,
    where: str | Path | None,
) -> GridMap:
    if occupied.all():
        raise MapError("map has no free cell", where)
    return GridMap(occupied, float(cell_size_m), origin_xy_m, name)


def _check_cell_size(cell_size_m: object, where: str | Path | None) -> None:
    value = real_or_none(cell_size_m)
    if value is None or not (math.isfinite(value) and value > 0):
        raise MapError(f"cell size must be a positive number of metres, got {cell_size_m!r}", where)


def _check_side_lengths(height: int, width: int, where: str | Path | None, line: int | None = None) -> None:
    if height > MAX_SIDE or width > MAX_SIDE or height * width > MAX_CELLS:
        raise MapError(
            f"map of {height} x {width} cells is too large (at most {MAX_SIDE} per side and {MAX_CELLS} cells)",
            where,
            line,
        )


def _check_row_widths(widths: list[int], expected: int, first_line: int, where: str | Path | None) -> None:
    bad = np.flatnonzero(np.asarray(widths) != expected)
    if bad.size:
        row = int(bad[0])
        raise MapError(f"row {row + 1} has {widths[row]} cells, expected {expected}", where, first_line + row)


def real_or_none(value: object) -> float | None:
    """The value as a float if it is a real number (bools excluded), else None."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    return float(value)


def _yaml_key_line(text: str, key: str) -> int | None:
    """1-based line of a top-level ``key:`` in YAML text, for error messages."""
    for number, line in enumerate(text.splitlines(), start=1):
        if line.startswith(f"{key}:") or line.startswith(f"{key} :"):
            return number
    return None


def _shorten(text: str, limit: int = 40) -> str:
    return text if len(text) <= limit else text[:limit] + "..."


def _open(path: Path) -> BinaryIO:
    try:
        return path.open("rb")
    except OSError as err:
        raise MapError(f"cannot read file: {err.strerror}", path) from None


def _read_bytes(path: Path) -> bytes:
    with _open(path) as f:
        try:
            return f.read()
        except OSError as err:
            raise MapError(f"cannot read file: {err.strerror}", path) from None


def _read_text(path: Path) -> str:
    try:
        return _read_bytes(path).decode("utf-8")
    except UnicodeDecodeError as err:
        raise MapError(f"not UTF-8 text (byte {err.start})", path) from None
