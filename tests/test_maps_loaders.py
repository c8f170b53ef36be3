"""Map file loaders: every format, every error, boundary closing and the bundled Moving AI maps."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy import ndimage

from mjexplore.errors import MapError
from mjexplore.maps import GridMap, load_map, parse_ascii
from mjexplore.maps import loaders
from mjexplore.paths import MAPS_DIR

# 'passable' column of /work/shared/maps/SOURCES.md (cells that are '.', 'G' or 'S').
BUNDLED_PASSABLE = {
    "AR0402SR.map": 1075,
    "arena.map": 2054,
    "den312d.map": 2445,
    "empty-16-16.map": 256,
    "empty-8-8.map": 64,
    "ht_chantry.map": 7461,
    "maze-128-128-10.map": 14818,
    "maze-32-32-2.map": 666,
    "orz201d.map": 745,
    "random-32-32-10.map": 922,
    "room-32-32-4.map": 682,
    "room-64-64-8.map": 3232,
    "warehouse-10-20-10-2-1.map": 5699,
    "Berlin_1_256.map": 47540,
    "empty-32-32.map": 1024,
    "random-64-64-10.map": 3687,
}
BUNDLED_SHAPES = {"warehouse-10-20-10-2-1.map": (63, 161), "Berlin_1_256.map": (256, 256), "den312d.map": (81, 65), "ht_chantry.map": (141, 162)}


def write(directory: Path, name: str, content: str | bytes) -> Path:
    path = directory / name
    path.write_bytes(content.encode() if isinstance(content, str) else content)
    return path


def moving_ai(rows: list[str], eol: str = "\n", final_newline: bool = True) -> str:
    lines = ["type octile", f"height {len(rows)}", f"width {len(rows[0])}", "map", *rows]
    return eol.join(lines) + (eol if final_newline else "")


def grid_of(rows: list[str], wall: str = "#") -> np.ndarray:
    return np.array([[c == wall for c in row] for row in rows])


def raise_message(path: Path, **kwargs) -> str:
    with pytest.raises(MapError) as info:
        load_map(path, **kwargs)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}:")
    return message


# ---------------------------------------------------------------- Moving AI


def test_moving_ai_every_character(tmp_path):
    path = write(tmp_path, "chars.map", moving_ai([".GS@OTW", "@@@@@@@"]))
    grid = load_map(path, close_boundary=False)
    assert grid.occupied.tolist() == [[False, False, False, True, True, True, True], [True] * 7]
    assert grid.name == "chars"
    assert grid.cell_size_m == 1.0 and grid.origin_xy_m == (0.0, 0.0)


@pytest.mark.parametrize(
    "text",
    [
        moving_ai(["@.@", "..@"]),
        moving_ai(["@.@", "..@"], eol="\r\n"),
        moving_ai(["@.@", "..@"], final_newline=False),
        moving_ai(["@.@", "..@"], eol="\r\n", final_newline=False),
        moving_ai(["@.@", "..@"]) + "\n\n  \n",
        "width 3\nmap\n@.@\n..@\n".replace("width 3\n", "width 3\nheight 2\ntype octile\n"),
    ],
    ids=["lf", "crlf", "no-final-newline", "crlf-no-final-newline", "trailing-blank-lines", "header-order"],
)
def test_moving_ai_line_endings_and_header_order(tmp_path, text):
    grid = load_map(write(tmp_path, "m.map", text), close_boundary=False)
    assert grid.occupied.tolist() == [[True, False, True], [False, False, True]]


HEADER = "type octile\nheight 3\nwidth 4\nmap\n"


@pytest.mark.parametrize(
    "content, line, problem",
    [
        (HEADER + "....\n..@\n....\n", 6, "row 2 has 3 cells, expected 4"),
        (HEADER + "....\n.....\n....\n", 6, "row 2 has 5 cells, expected 4"),
        (HEADER + "....\n....\n", 6, "expected 3 rows after 'map', found 2"),
        (HEADER + "....\n....\n....\n....\n", 8, "extra row after the 3 rows"),
        (HEADER + "....\n....\n....\n\n....\n", 8, "extra row after the 3 rows"),
        (HEADER + "....\n..x.\n....\n", 6, "unknown character 'x' in column 3"),
        (HEADER + "....\n... \n....\n", 6, "unknown character ' ' in column 4"),
        (HEADER + "....\n.\t..\n....\n", 6, "unknown character '\\t' in column 2"),
        ("type octile\nwidth 4\nmap\n....\n", 3, "no 'height' line"),
        ("type octile\nheight 1\nmap\n....\n", 3, "no 'width' line"),
        ("type octile\nheight 1\nwidth 4\n....\n", 4, "missing 'map' line"),
        ("type octile\nheight x\nwidth 4\nmap\n....\n", 2, "height must be a positive integer, got 'x'"),
        ("type octile\nheight 1\nwidth 4.5\nmap\n....\n", 3, "width must be a positive integer, got '4.5'"),
        ("type octile\nheight 0\nwidth 4\nmap\n", 2, "height must be a positive integer, got '0'"),
        ("type octile\nheight -2\nwidth 4\nmap\n", 2, "height must be a positive integer"),
        ("type octile\nheight 1\nheight 1\nwidth 4\nmap\n....\n", 3, "header repeats 'height'"),
        ("type octile\nsize 4\nheight 1\nwidth 4\nmap\n....\n", 2, "unknown header line 'size 4'"),
        (HEADER + "@@@@\n@@@@\n@@@@\n", None, "map has no free cell"),
        (f"type octile\nheight {loaders.MAX_SIDE + 1}\nwidth 2\nmap\n..\n", 2, "too large"),
        ("type octile\nheight 10000\nwidth 10000\nmap\n..\n", 4, "10000 x 10000 cells is too large"),
    ],
)
def test_moving_ai_errors(tmp_path, content, line, problem):
    path = write(tmp_path, "bad.map", content)
    message = raise_message(path)
    where = f"{path}:{line}: " if line is not None else f"{path}: "
    assert message.startswith(where), message
    assert problem in message


def test_moving_ai_missing_map_line_at_end_of_file(tmp_path):
    message = raise_message(write(tmp_path, "head.map", "type octile\nheight 2\nwidth 2\n"))
    assert "missing 'map' line" in message


def test_moving_ai_non_ascii_character_reported(tmp_path):
    path = write(tmp_path, "u.map", HEADER.encode() + b"....\n.\xc3\xa9.\n....\n")
    message = raise_message(path)
    assert f"{path}:6:" in message and "byte 0xc3 in column 2" in message


def test_moving_ai_file_far_longer_than_header_refused(tmp_path):
    path = write(tmp_path, "long.map", "type octile\nheight 1\nwidth 1\nmap\n.\n" + "\n" * 70000)
    assert "far longer" in raise_message(path)


def test_moving_ai_512_parses_exactly(tmp_path):
    # Its speed is a benchmark, not a test: python benchmarks/bench_map_loading.py.
    rng = np.random.default_rng(0)
    cells = np.where(rng.random((512, 512)) < 0.3, ord("@"), ord("."))
    cells[:, 5] = ord("T")
    rows = ["".join(map(chr, row)) for row in cells]
    grid = load_map(write(tmp_path, "big.map", moving_ai(rows)), close_boundary=False)
    np.testing.assert_array_equal(grid.occupied, cells != ord("."))


@pytest.mark.parametrize("name", sorted(BUNDLED_PASSABLE))
def test_bundled_moving_ai_maps_match_sources(name):
    grid = load_map(MAPS_DIR / name, close_boundary=False)
    assert grid.free_count == BUNDLED_PASSABLE[name]
    assert grid.name == Path(name).stem
    if name in BUNDLED_SHAPES:
        assert grid.shape == BUNDLED_SHAPES[name]
    closed = load_map(MAPS_DIR / name)
    assert closed.boundary_is_closed()
    assert closed.free_count == grid.free_count


def test_every_bundled_map_has_an_expected_count():
    assert sorted(p.name for p in MAPS_DIR.glob("*.map")) == sorted(BUNDLED_PASSABLE)


# ---------------------------------------------------------------- common errors and options


def test_missing_file(tmp_path):
    message = raise_message(tmp_path / "nope.map")
    assert message == f"{tmp_path / 'nope.map'}: no such map file"


def test_directory_is_not_a_map(tmp_path):
    directory = tmp_path / "dir.map"
    directory.mkdir()
    assert "not a regular file" in raise_message(directory)


def test_unknown_suffix_lists_supported(tmp_path):
    message = raise_message(write(tmp_path, "m.xyz", "#.#"))
    assert "'.xyz'" in message
    for suffix in (".map", ".yaml", ".yml", ".png", ".pgm", ".bmp", ".jpg", ".txt", ".ascii"):
        assert suffix in message


@pytest.mark.parametrize("cell_size", [0.0, -1.0, float("nan"), float("inf"), True, "1"])
def test_bad_cell_size(tmp_path, cell_size):
    path = write(tmp_path, "m.txt", "#.#\n")
    assert "cell size must be a positive number" in raise_message(path, cell_size_m=cell_size)
    with pytest.raises(MapError, match="cell size"):
        parse_ascii("#.#", cell_size_m=cell_size)


def test_cell_size_override(tmp_path):
    grid = load_map(write(tmp_path, "m.map", moving_ai(["@.@"])), cell_size_m=0.25, close_boundary=False)
    assert grid.cell_size_m == 0.25
    assert grid.size_m == (0.75, 0.25)


# ---------------------------------------------------------------- ASCII


def test_parse_ascii_indented_fixture():
    grid = parse_ascii(
        """
        #####
        #..##
        #####
        """,
        name="fixture",
        cell_size_m=0.5,
    )
    assert grid.occupied.tolist() == grid_of(["#####", "#..##", "#####"]).tolist()
    assert grid.name == "fixture" and grid.cell_size_m == 0.5


def test_parse_ascii_crlf_and_no_final_newline():
    assert parse_ascii("##\r\n#.\r\n").occupied.tolist() == [[True, True], [True, False]]
    assert parse_ascii("##\n#.").occupied.tolist() == [[True, True], [True, False]]


def test_parse_ascii_keeps_open_boundary():
    grid = parse_ascii("...\n.#.")
    assert grid.shape == (2, 3) and not grid.boundary_is_closed()


@pytest.mark.parametrize(
    "text, line, problem",
    [
        ("###\n# #\n###\n", 2, "unknown character ' ' in column 2"),
        ("\n###\n#.@\n###\n", 3, "unknown character '@' in column 3"),
        ("###\n#.█\n", 2, "unknown character '█' in column 3"),
        ("  ###\n  #.#\n  #x#\n", 3, "unknown character 'x' in column 4"),
        ("###\n#.\n###\n", 2, "row 2 has 2 cells, expected 3"),
        ("###\n#.#\n\n###\n", 3, "row 3 has 0 cells, expected 3"),
        ("###\n###\n", None, "map has no free cell"),
        ("\n  \n", None, "map text has no rows"),
    ],
)
def test_parse_ascii_errors(text, line, problem):
    with pytest.raises(MapError) as info:
        parse_ascii(text, source="inline.txt")
    where = f"inline.txt:{line}: " if line is not None else "inline.txt: "
    assert str(info.value).startswith(where), str(info.value)
    assert problem in str(info.value)
    assert info.value.line == line


def test_parse_ascii_error_names_map_when_no_source():
    with pytest.raises(MapError, match=r"^fixture:1: unknown character 'o'"):
        parse_ascii("#o#", name="fixture")


def test_ascii_file_loads(tmp_path):
    grid = load_map(write(tmp_path, "hall.ascii", "####\n#..#\n####\n"))
    assert grid.name == "hall" and grid.free_count == 2 and grid.shape == (3, 4)


def test_ascii_file_error_names_file(tmp_path):
    path = write(tmp_path, "bad.txt", "###\n#.#\n#.\n")
    assert raise_message(path) == f"{path}:3: row 3 has 2 cells, expected 3"


def test_ascii_file_not_utf8(tmp_path):
    assert "not UTF-8 text" in raise_message(write(tmp_path, "bin.txt", b"#.\xff\n"))


def test_tiny_bundled_maps():
    room = load_map(MAPS_DIR / "tiny" / "room5.txt")
    assert room.shape == (5, 5) and room.free_count == 9 and room.origin_xy_m == (0.0, 0.0)

    corridor = load_map(MAPS_DIR / "tiny" / "corridor.txt")
    assert corridor.shape == (3, 12) and corridor.free_count == 10

    rooms = load_map(MAPS_DIR / "tiny" / "two_rooms.txt")
    assert rooms.origin_xy_m == (0.0, 0.0)  # already closed: not padded
    assert ndimage.label(rooms.free)[1] == 1
    wall_column = rooms.occupied[:, 5]
    doors = np.flatnonzero(~wall_column[1:-1]) + 1
    assert doors.tolist() == [3]
    blocked = rooms.free.copy()
    blocked[3, 5] = False
    assert ndimage.label(blocked)[1] == 2  # the door is the only way between the rooms


# ---------------------------------------------------------------- boundary closing


def test_open_map_is_padded_keeping_world_coordinates(tmp_path):
    path = write(tmp_path, "open.txt", "...\n.#.\n")
    raw = load_map(path, cell_size_m=0.5, close_boundary=False)
    closed = load_map(path, cell_size_m=0.5)
    assert closed.shape == (4, 5)
    assert closed.boundary_is_closed()
    np.testing.assert_array_equal(closed.occupied[1:-1, 1:-1], raw.occupied)
    assert closed.origin_xy_m == (-0.5, -0.5)
    rows, cols = np.indices(raw.shape)
    np.testing.assert_allclose(closed.cell_to_world(rows + 1, cols + 1), raw.cell_to_world(rows, cols))


def test_closed_map_is_unchanged(tmp_path):
    path = write(tmp_path, "closed.txt", "###\n#.#\n###\n")
    assert load_map(path).shape == (3, 3)
    assert load_map(path) == load_map(path, close_boundary=False)
    assert load_map(path).origin_xy_m == (0.0, 0.0)


# ---------------------------------------------------------------- plain images


def image_pattern() -> np.ndarray:
    """(16, 24) uint8: walls (0) around, a free (255) room, one wall block inside."""
    pixels = np.zeros((16, 24), dtype=np.uint8)
    pixels[8:16, 8:24] = 255
    pixels[8:16, 16:24] = 0
    pixels[0:8, 0:8] = 255
    return pixels


@pytest.mark.parametrize("suffix", [".png", ".pgm", ".bmp", ".jpg"])
def test_image_formats(tmp_path, suffix):
    pixels = image_pattern()
    path = tmp_path / f"plan{suffix}"
    params = [cv2.IMWRITE_JPEG_QUALITY, 100] if suffix == ".jpg" else []
    assert cv2.imwrite(str(path), pixels, params)
    grid = load_map(path, close_boundary=False)
    assert grid.name == "plan"
    np.testing.assert_array_equal(grid.occupied, pixels < 128)
    # Row 0 of the image is the top row of the map: the free block at the image's top left is at high y.
    assert grid.is_free_world(0.5, 15.5) and not grid.is_free_world(0.5, 0.5)


def test_image_threshold_is_mid_grey(tmp_path):
    path = tmp_path / "grey.png"
    cv2.imwrite(str(path), np.array([[0, 127, 128, 255]], dtype=np.uint8))
    assert load_map(path, close_boundary=False).occupied.tolist() == [[True, True, False, False]]


def test_colour_alpha_and_16_bit_images(tmp_path):
    bgra = np.zeros((2, 3, 4), dtype=np.uint8)
    bgra[:, :, :3] = 255
    bgra[:, :, 3] = 255
    bgra[0, 0, :3] = (0, 0, 60)  # dark red: wall
    bgra[1, 2, 3] = 0  # transparent white: not known free, so wall
    cv2.imwrite(str(tmp_path / "rgba.png"), bgra)
    cv2.imwrite(str(tmp_path / "rgb.png"), bgra[:, :, :3])
    assert load_map(tmp_path / "rgba.png", close_boundary=False).occupied.tolist() == [
        [True, False, False],
        [False, False, True],
    ]
    assert load_map(tmp_path / "rgb.png", close_boundary=False).occupied.tolist() == [
        [True, False, False],
        [False, False, False],
    ]
    deep = np.array([[0, 30000, 40000, 65535]], dtype=np.uint16)
    cv2.imwrite(str(tmp_path / "deep.png"), deep)
    assert load_map(tmp_path / "deep.png", close_boundary=False).occupied.tolist() == [[True, True, False, False]]


def test_image_errors(tmp_path):
    assert "cannot decode image" in raise_message(write(tmp_path, "junk.png", b"not an image"))
    cv2.imwrite(str(tmp_path / "black.png"), np.zeros((4, 4), dtype=np.uint8))
    assert raise_message(tmp_path / "black.png") == f"{tmp_path / 'black.png'}: map has no free cell"


def png_header(width: int, height: int) -> bytes:
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    return b"\x89PNG\r\n\x1a\n" + struct.pack(">I", len(ihdr)) + chunk + struct.pack(">I", zlib.crc32(chunk))


def test_oversized_png_refused_from_its_header(tmp_path):
    path = write(tmp_path, "huge.png", png_header(loaders.MAX_SIDE + 1, 4))
    assert "too large" in raise_message(path)
    path = write(tmp_path, "many.png", png_header(10000, 10000))
    assert "10000 x 10000 cells is too large" in raise_message(path)


@pytest.mark.parametrize("suffix, from_header", [(".png", True), (".pgm", True), (".bmp", True), (".jpg", False)])
def test_image_size_read_from_header(tmp_path, suffix, from_header):
    path = tmp_path / f"size{suffix}"
    cv2.imwrite(str(path), np.full((3, 70), 255, dtype=np.uint8))
    assert loaders._image_header_size(path.read_bytes()) == ((3, 70) if from_header else None)


@pytest.mark.parametrize("suffix", [".pgm", ".bmp", ".jpg"])
def test_oversized_images_refused(tmp_path, monkeypatch, suffix):
    path = tmp_path / f"wide{suffix}"
    cv2.imwrite(str(path), np.full((2, 40), 255, dtype=np.uint8))
    monkeypatch.setattr(loaders, "MAX_SIDE", 32)
    assert "2 x 40 cells is too large" in raise_message(path)


# ---------------------------------------------------------------- ROS map_server


def ros_pair(directory: Path, pixels: np.ndarray, yaml_text: str, image: str = "floor.pgm") -> Path:
    assert cv2.imwrite(str(directory / image), pixels)
    return write(directory, "floor.yaml", yaml_text)


# 0 = occupied (black), 254 = free (white), 205 = unknown (map_server's grey).
ROS_PIXELS = np.array([[0, 254, 205, 254], [254, 254, 254, 0]], dtype=np.uint8)


def test_ros_yaml_trinary(tmp_path):
    path = ros_pair(
        tmp_path,
        ROS_PIXELS,
        "image: floor.pgm\nresolution: 0.05\norigin: [-2.0, 3.5, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n",
    )
    grid = load_map(path, close_boundary=False)
    assert grid.occupied.tolist() == [[True, False, True, False], [False, False, False, True]]
    assert grid.cell_size_m == 0.05
    assert grid.origin_xy_m == (-2.0, 3.5)
    assert grid.name == "floor"
    assert grid.cell_to_world(1, 0) == pytest.approx((-2.0 + 0.025, 3.5 + 0.025))


def test_ros_yaml_negate_and_thresholds(tmp_path):
    base = "image: floor.pgm\nresolution: 1.0\norigin: [0, 0, 0]\n"
    # negate: p = v / 255, so black is free and white (p = 0.996) is occupied; grey (p = 0.80) too.
    grid = load_map(ros_pair(tmp_path, ROS_PIXELS, base + "negate: 1\n"), close_boundary=False)
    assert grid.occupied.tolist() == [[False, True, True, True], [True, True, True, False]]
    # Grey has p = 0.196; with free_thresh 0.2 it counts as free. Defaults apply when keys are left out.
    grid = load_map(ros_pair(tmp_path, ROS_PIXELS, base + "free_thresh: 0.2\n"), close_boundary=False)
    assert grid.occupied.tolist() == [[True, False, False, False], [False, False, False, True]]


def test_ros_yaml_modes(tmp_path):
    bgra = np.full((1, 3, 4), 255, dtype=np.uint8)
    bgra[0, 2, 3] = 100  # half transparent
    base = "image: floor.png\nresolution: 1\norigin: [0, 0, 0]\n"
    trinary = load_map(ros_pair(tmp_path, bgra, base, "floor.png"), close_boundary=False)
    assert trinary.occupied.tolist() == [[False, False, False]]
    scale = load_map(ros_pair(tmp_path, bgra, base + "mode: scale\n", "floor.png"), close_boundary=False)
    assert scale.occupied.tolist() == [[False, False, True]]
    raw_pixels = np.array([[0, 10, 50, 100, 255]], dtype=np.uint8)  # occupancy percent; 255 unknown
    raw = load_map(ros_pair(tmp_path, raw_pixels, base + "mode: raw\nnegate: 1\n", "floor.png"), close_boundary=False)
    assert raw.occupied.tolist() == [[False, False, True, True, True]]


def test_ros_yaml_trinary_averages_alpha_in_as_map_server_does(tmp_path):
    # BGRA: opaque black, opaque 205 grey, transparent white, opaque white. Trinary means all four channels
    # (ROS 1 and Nav2 alike): black 63.75 (p 0.75, occupied), grey 217.5 (p 0.15, free!), transparent white
    # 191.25 (p 0.25, unknown). Scale leaves alpha out and makes any transparency unknown.
    bgra = np.array([[[0, 0, 0, 255], [205, 205, 205, 255], [255, 255, 255, 0], [255, 255, 255, 255]]], np.uint8)
    base = "image: floor.png\nresolution: 1\norigin: [0, 0, 0]\n"
    trinary = load_map(ros_pair(tmp_path, bgra, base, "floor.png"), close_boundary=False)
    assert trinary.occupied.tolist() == [[True, False, True, False]]
    scale = load_map(ros_pair(tmp_path, bgra, base + "mode: scale\n", "floor.png"), close_boundary=False)
    assert scale.occupied.tolist() == [[True, True, True, False]]
    grey = load_map(ros_pair(tmp_path, bgra[..., :3].copy(), base, "floor.png"), close_boundary=False)
    assert grey.occupied.tolist() == [[True, True, False, False]]  # without alpha, 205 is unknown


def test_ros_yaml_raw_reads_the_rounded_mean_as_a_percent(tmp_path):
    # Nav2 rounds the channel mean: 19.67 -> 20 (p 0.20, not below free_thresh 0.197), 19.33 -> 19 (free).
    bgr = np.array([[[19, 20, 20], [19, 19, 20]]], dtype=np.uint8)
    path = ros_pair(tmp_path, bgr, "image: floor.png\nresolution: 1\norigin: [0, 0, 0]\nmode: raw\n"
                    "free_thresh: 0.197\n", "floor.png")
    assert load_map(path, close_boundary=False).occupied.tolist() == [[True, False]]


def test_ros_yaml_resolution_is_read_for_notes(tmp_path):
    path = ros_pair(tmp_path, ROS_PIXELS, "image: floor.pgm\nresolution: 0.05\norigin: [0, 0, 0]\n")
    assert loaders.ros_yaml_resolution_m(path) == 0.05
    assert loaders.ros_yaml_resolution_m(write(tmp_path, "bad.yaml", "resolution: [1\n")) is None
    assert loaders.ros_yaml_resolution_m(write(tmp_path, "no.yaml", "resolution: -1\n")) is None
    assert loaders.ros_yaml_resolution_m(tmp_path / "missing.yaml") is None
    assert loaders.ros_yaml_resolution_m(write(tmp_path, "m.txt", ".")) is None


def test_ros_yaml_cell_size_override_and_closing(tmp_path):
    pixels = np.full((2, 2), 254, dtype=np.uint8)
    path = ros_pair(tmp_path, pixels, "image: floor.pgm\nresolution: 0.1\norigin: [1.0, 2.0, 0.0]\n")
    assert load_map(path, cell_size_m=0.5, close_boundary=False).cell_size_m == 0.5
    closed = load_map(path)
    assert closed.shape == (4, 4)
    assert closed.origin_xy_m == pytest.approx((0.9, 1.9))
    assert closed.cell_to_world(1, 1) == pytest.approx((1.05, 2.15))


def test_ros_yaml_yml_suffix_and_image_in_subfolder(tmp_path):
    (tmp_path / "img").mkdir()
    cv2.imwrite(str(tmp_path / "img" / "f.pgm"), ROS_PIXELS)
    path = write(tmp_path, "f.yml", "image: img/f.pgm\nresolution: 1\norigin: [0, 0, 0]\n")
    assert load_map(path, close_boundary=False).free_count == 5


@pytest.mark.parametrize(
    "yaml_text, line, problem",
    [
        ("image: floor.pgm\nresolution: 1\norigin: [0, 0, 0.5]\n", 3, "origin yaw 0.5 is not supported"),
        ("image: floor.pgm\norigin: [0, 0, 0]\n", None, "lacks key(s) resolution"),
        ("resolution: 1\n", None, "lacks key(s) image, origin"),
        ("- image\n- floor.pgm\n", None, "must be a mapping"),
        ("just text\n", None, "must be a mapping"),
        ("", None, "must be a mapping"),
        ("image: [floor.pgm\nresolution: 1\n", 2, "not valid YAML"),
        ("image: other.pgm\nresolution: 1\norigin: [0, 0, 0]\n", 1, "other.pgm' named by 'image' does not exist"),
        ("image: 3\nresolution: 1\norigin: [0, 0, 0]\n", 1, "'image' must be a file name"),
        ("image: floor.pgm\nresolution: 0\norigin: [0, 0, 0]\n", 2, "'resolution' must be a positive number"),
        ("image: floor.pgm\nresolution: abc\norigin: [0, 0, 0]\n", 2, "'resolution' must be a positive number"),
        ("image: floor.pgm\nresolution: 1\norigin: [0, 0]\n", 3, "'origin' must be [x, y, yaw]"),
        ("image: floor.pgm\nresolution: 1\norigin: [0, a, 0]\n", 3, "'origin' must be [x, y, yaw]"),
        ("image: floor.pgm\nresolution: 1\norigin: [0, 0, 0]\nnegate: 2\n", 4, "'negate' must be 0 or 1"),
        ("image: floor.pgm\nresolution: 1\norigin: [0, 0, 0]\noccupied_thresh: 1.5\n", 4, "'occupied_thresh'"),
        ("image: floor.pgm\nresolution: 1\norigin: [0, 0, 0]\nfree_thresh: 0.9\n", 4, "must not exceed"),
        ("image: floor.pgm\nresolution: 1\norigin: [0, 0, 0]\nmode: fancy\n", 4, "'mode' must be one of"),
        ("image: floor.pgm\nresolution: .inf\norigin: [0, 0, 0]\n", 2, "'resolution' must be a positive number"),
        ("image: floor.pgm\nresolution: 1\norigin: [.nan, 0, 0]\n", 3, "'origin' must be [x, y, yaw] finite"),
        ("image: floor.pgm\nresolution: 1\norigin: [0, -.inf, 0]\n", 3, "'origin' must be [x, y, yaw] finite"),
        ("image: floor.pgm\nresolution: 1\norigin: [0, 0, .nan]\n", 3, "'origin' must be [x, y, yaw] finite"),
    ],
)
def test_ros_yaml_errors(tmp_path, yaml_text, line, problem):
    path = ros_pair(tmp_path, ROS_PIXELS, yaml_text)
    message = raise_message(path)
    where = f"{path}:{line}: " if line is not None else f"{path}: "
    assert message.startswith(where), message
    assert problem in message


def test_ros_yaml_no_free_cell_names_image(tmp_path):
    grey = np.full((3, 3), 205, dtype=np.uint8)
    path = ros_pair(tmp_path, grey, "image: floor.pgm\nresolution: 1\norigin: [0, 0, 0]\n")
    with pytest.raises(MapError, match=r"floor\.pgm: map has no free cell$"):
        load_map(path)


def test_load_map_returns_gridmap(tmp_path):
    assert isinstance(load_map(write(tmp_path, "m.txt", ".")), GridMap)


def test_the_held_out_game_crops_are_bundled_with_one_large_free_region():
    import cv2

    from mjexplore.maps.catalog import bundled_maps, resolve_map

    crops = [m for m in bundled_maps() if m.startswith("crops/")]
    assert len(crops) == 6
    for name in crops:
        grid = resolve_map(name)
        n, labels = cv2.connectedComponents(grid.free.astype(np.uint8), connectivity=4)
        assert grid.shape == (58, 58) and np.bincount(labels.ravel())[1:].max() >= 0.5 * 56 * 56
