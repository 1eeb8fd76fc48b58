"""HouseExpo loading: real plans load unchanged; every kind of malformed plan is an InputError."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from explorer.errors import InputError
from explorer.world.floorplan import REQUIRED_KEYS, load_plan, parse_plan, plan_to_json

DATA = Path(__file__).parent / "data"
SMALL = DATA / "0004d52d1aeeb8ae6de39d6bd993e992.json"
LARGE = DATA / "0a1b29dba355df2ab02630133187bfab.json"

# The two HouseExpo files as released (their sha256 there); tests/data/README.md.
RELEASED_SHA256 = {
    SMALL: "990e9408a75deb002a59bb8196e94feb623328289da6a3779d38e3eacd351ca2",
    LARGE: "30a679b267df712356e9549f823677a092660da63c4d1ef44051b942b8f595f7",
}


def test_houseexpo_copies_are_the_released_bytes() -> None:
    import hashlib

    for path, digest in RELEASED_SHA256.items():
        assert hashlib.sha256(path.read_bytes()).hexdigest() == digest, path


SQUARE = {
    "verts": [[0.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, 0.0]],
    "id": "square",
    "room_category": {"Room": [[0.0, 0.0, 1.0, 1.0]]},
    "room_num": 1,
    "bbox": {"min": [0.0, 0.0], "max": [1.0, 1.0]},
}


def _text(**changes: object) -> str:
    d = json.loads(json.dumps(SQUARE))
    for k, v in changes.items():
        if v is None:
            del d[k]
        else:
            d[k] = v
    return json.dumps(d)


@pytest.mark.parametrize(
    ("path", "n_verts", "bbox_max", "room_num"),
    [(SMALL, 147, (10.17, 8.16), 4), (LARGE, 434, (11.38, 10.85), 7)],
)
def test_real_houseexpo_plan_loads_unchanged(
    path: Path, n_verts: int, bbox_max: tuple[float, float], room_num: int
) -> None:
    text = path.read_text()
    raw = json.loads(text)
    plan = load_plan(path)
    assert plan.plan_id == path.stem == raw["id"]
    assert plan.verts.shape == (n_verts, 2) and plan.verts.dtype == np.float64
    np.testing.assert_array_equal(plan.verts, np.array(raw["verts"]))
    assert plan.bbox_min == (0.1, 0.1) and plan.bbox_max == bbox_max
    assert plan.room_num == room_num
    assert plan.room_category == raw["room_category"]
    assert plan.source_text == text


def test_segments_close_the_polygon() -> None:
    plan = load_plan(SMALL)
    seg = plan.segments()
    assert seg.shape == (147, 4)
    np.testing.assert_array_equal(seg[:, :2], plan.verts)
    np.testing.assert_array_equal(seg[:-1, 2:], seg[1:, :2])
    np.testing.assert_array_equal(seg[-1, 2:], plan.verts[0])  # the closing edge


def test_area_of_hand_made_square() -> None:
    assert parse_plan(_text()).area_m2 == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("", "empty"),
        ("   \n", "empty"),
        ("{not json", "not valid JSON"),
        ("[1, 2, 3]", "JSON object"),
        (_text(verts=None), "missing key(s) verts"),
        (_text(bbox=None, id=None), "missing key(s) id, bbox"),
        (_text(verts=[[0, 0], [1, 1]]), "at least 3 vertices"),
        (_text(verts="abc"), "at least 3 vertices"),
        (_text(verts=[[0, 0], [0, 1], [1, 1], [1]]), "pair [x, y]"),
        (_text(verts=[[0, 0], [0, 1], [1, "1"], [1, 0]]), "must be a number"),
        (_text(verts=[[0, 0], [0, 1], [1, True], [1, 0]]), "must be a number"),
        (_text(verts=[[0, 0], [0, 1], [1, float("nan")], [1, 0]]), "finite"),
        (_text(verts=[[0, 0], [0, 1], [1, float("inf")], [1, 0]]), "finite"),
        (_text(verts=[[0, 0], [0.5, 0.5], [1, 1]]), "zero area"),
        (_text(verts=[[0, 0], [1, 1], [1, 0], [0, 0.5]]), "intersect"),  # bow tie
        (_text(verts=[[0, 0], [0, 1], [0, 1], [1, 1], [1, 0]]), "zero-length"),
        (_text(verts=[[0, 0], [0, 1], [1, 1], [1, 0], [0, 0]]), "zero-length"),  # closed
        (_text(verts=[[0, 0], [0, 1], [1, 1], [1, 0], [1, 0.5]]), "folds back"),
        # a square with a slit that touches the opposite wall: the free space is cut in two
        (
            _text(verts=[[0, 0], [0, 1], [0.5, 1], [0.5, 0], [0.6, 0], [0.6, 1], [1, 1], [1, 0]]),
            "intersect or touch",
        ),
        (_text(bbox={"min": [0, 0], "max": [0.5, 1]}), "outside bbox"),
        (_text(bbox={"min": [1, 1], "max": [0, 0]}), "below bbox.max"),
        (_text(bbox=[0, 0, 1, 1]), "bbox must be an object"),
        (_text(room_num=-1), "room_num"),
        (_text(room_num=1.5), "room_num"),
        (_text(id=""), "id must be"),
        (_text(room_category=[]), "room_category"),
        (_text(room_category={"Room": [[0, 0, 1]]}), "[x1, y1, x2, y2]"),
    ],
)
def test_bad_plan_is_input_error(text: str, needle: str) -> None:
    with pytest.raises(InputError) as info:
        parse_plan(text, source="bad.json")
    message = str(info.value)
    assert needle in message
    assert "\n" not in message and message.startswith("bad.json")


def test_load_plan_missing_directory_and_binary(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="not found"):
        load_plan(tmp_path / "nope.json")
    with pytest.raises(InputError, match="is a directory"):
        load_plan(tmp_path)
    binary = tmp_path / "plan.json"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(InputError, match="UTF-8"):
        load_plan(binary)


def test_plan_to_json_round_trips_in_houseexpo_key_order() -> None:
    raw = json.loads(SMALL.read_text())
    shuffled = {k: raw[k] for k in reversed(list(raw))}
    text = plan_to_json(shuffled)
    assert list(json.loads(text)) == list(REQUIRED_KEYS)
    again = parse_plan(text)
    np.testing.assert_array_equal(again.verts, load_plan(SMALL).verts)
    with pytest.raises(InputError, match="lacks key"):
        plan_to_json({"verts": raw["verts"]})
    with pytest.raises(InputError, match="zero area"):
        plan_to_json({**raw, "verts": [[0.1, 0.1], [1, 1], [2, 2]]})
