"""Damaged ROS 2 bags: a seeded set of damaged copies of an exported bag either import the
original map or are refused with one "damaged bag" line, never a different map or a
traceback; bags without CRCs are named as such; info/verify say what a bag is."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from explog.cli import app
from explorer.errors import InputError
from recorder.ros2 import MSG, OCCUPANCY_GRID, BagGrid, read_occupancy_grid

ROOT = Path(__file__).resolve().parents[1]
LOG = ROOT / "datasets" / "reference_logs" / "two_rooms_PI_m_s0_all.mcap"
SEED = 20240533


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from recorder.ros2 import export_ros2_bag

    return export_ros2_bag(LOG, tmp_path_factory.mktemp("bag") / "bag").path


def _same(a: BagGrid, b: BagGrid) -> bool:
    return (
        np.array_equal(a.data, b.data)
        and (a.resolution_m, a.origin_m, a.time_s) == (b.resolution_m, b.origin_m, b.time_s)
        and a.frame_id == b.frame_id
    )


def _outcome(bag: Path, at: str = "last") -> BagGrid | str:
    """The grid read, or the refusal's line (any other exception fails the test)."""
    try:
        return read_occupancy_grid(bag, at=at)
    except InputError as exc:
        line = str(exc)
        assert "\n" not in line, line
        return line


def _messages(bag: Path) -> list[tuple[str, int, bytes]]:
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


def _rewrite(bag: Path, out: Path, messages: list[tuple[str, int, bytes]]) -> Path:
    """A bag of these messages, written (CRCs and all) as the exporter writes it."""
    from recorder.ros2 import _LATCHED, _typestore
    from recorder.ros2_storage import BagFileWriter

    out.mkdir()
    writer = BagFileWriter(
        out, out.name, {t: (k, t in _LATCHED) for t, k in MSG.items()}, _typestore()
    )
    for topic, t, raw in messages:
        writer.write(topic, t, raw)
    writer.close()
    return out


def test_exported_bag_has_crcs_zstd_and_reads_with_rosbags(bag: Path) -> None:
    from mcap.reader import make_reader
    from mcap.records import Chunk
    from mcap.stream_reader import StreamReader

    storage = bag / f"{bag.name}.mcap"
    chunks = [
        r for r in StreamReader(str(storage), emit_chunks=True).records if isinstance(r, Chunk)
    ]
    assert chunks and all(c.uncompressed_crc != 0 and c.compression == "zstd" for c in chunks)
    with storage.open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        header = reader.get_header()
        summary = reader.get_summary()
        assert summary is not None
        assert header.profile == "ros2"
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        assert {c.topic for c in summary.channels.values()} == set(MSG)
        assert "rosbag2" in {m.name for m in reader.iter_metadata()}
        grid_schema = next(s for s in summary.schemas.values() if s.name == OCCUPANCY_GRID)
        assert b"MSG: nav_msgs/MapMetaData" in grid_schema.data
    assert {t for t, _, _ in _messages(bag)} == set(MSG)  # rosbags' own reader takes it
    assert read_occupancy_grid(bag).unchecked == ""


def test_bag_decodes_with_mcap_ros2_support_if_installed(bag: Path) -> None:
    decoder = pytest.importorskip("mcap_ros2.decoder")
    from mcap.reader import make_reader

    with (bag / f"{bag.name}.mcap").open("rb") as f:
        reader = make_reader(f, decoder_factories=[decoder.DecoderFactory()])
        maps = [m for _, _, _, m in reader.iter_decoded_messages(topics=["/map"])]
    assert len(maps) == 3 and maps[-1].info.width == read_occupancy_grid(bag).data.shape[1]


def test_seeded_damaged_bags_import_the_original_map_or_are_refused(
    bag: Path, tmp_path: Path
) -> None:
    original = read_occupancy_grid(bag)
    middle = read_occupancy_grid(bag, at="12")
    assert not np.array_equal(original.data, middle.data)  # --at 12: the map at 11.6 s
    rng = np.random.default_rng(SEED)
    storage = bag / f"{bag.name}.mcap"
    data = storage.read_bytes()
    meta = (bag / "metadata.yaml").read_bytes()
    counts = {"same": 0, "refused": 0}
    cases: list[tuple[str, bytes, bytes]] = []
    for k in range(120):
        kind = ("flip", "zero", "cut", "meta")[k % 4]
        damaged, yaml = bytearray(data), bytearray(meta)
        if kind == "flip":
            for _ in range(int(rng.integers(1, 4))):
                i = int(rng.integers(len(damaged)))
                damaged[i] ^= 1 << int(rng.integers(8))
        elif kind == "zero":
            n = int(rng.integers(1, 4097))
            i = int(rng.integers(len(damaged) - 1))
            damaged[i : i + n] = bytes(len(damaged[i : i + n]))
        elif kind == "cut":
            damaged = damaged[: int(rng.integers(len(damaged)))]
        else:
            i = int(rng.integers(len(yaml)))
            yaml[i] ^= 1 << int(rng.integers(8))
        cases.append((kind, bytes(damaged), bytes(yaml)))
    for k, (kind, damaged, yaml) in enumerate(cases):
        copy = tmp_path / f"d{k}"
        copy.mkdir()
        (copy / f"{bag.name}.mcap").write_bytes(damaged)
        (copy / "metadata.yaml").write_bytes(yaml)
        at, expected = (("last", original), ("12", middle))[(k // 4) % 2]
        got = _outcome(copy, at)
        if isinstance(got, str):
            assert "damaged bag" in got or kind == "meta", (kind, got)
            counts["refused"] += 1
        else:
            assert _same(got, expected), f"case {k} ({kind}) imported another map"
            counts["same"] += 1
        shutil.rmtree(copy)
    assert counts["refused"] >= 80  # nearly every damage to the MCAP file is detected


def test_crafted_map_messages_import_as_written_or_are_refused(bag: Path, tmp_path: Path) -> None:
    """A /map message altered before it was written (its CRCs are right): the import reads
    exactly what rosbags' reader decodes from it, or refuses it in one line."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    messages = _messages(bag)
    last = max(i for i, (t, _, _) in enumerate(messages) if t == "/map")
    raw = messages[last][2]
    rng = np.random.default_rng(SEED + 1)
    refused = 0
    for k in range(24):
        crafted = bytearray(raw)
        how = k % 4
        if how == 0:  # the header fields: sizes, resolution, origin
            i = int(rng.integers(4, min(len(crafted), 140)))
            crafted[i] ^= 1 << int(rng.integers(8))
        elif how == 1:  # the cell values
            i = int(rng.integers(140, len(crafted)))
            crafted[i] = int(rng.integers(256))
        elif how == 2:
            crafted = crafted[: int(rng.integers(4, len(crafted)))]
        else:
            crafted += bytes(rng.integers(0, 256, int(rng.integers(1, 64)), dtype=np.uint8))
        out = _rewrite(
            bag,
            tmp_path / f"c{k}",
            [*messages[:last], ("/map", messages[last][1], bytes(crafted)), *messages[last + 1 :]],
        )
        got = _outcome(out)
        if isinstance(got, str):
            assert got.startswith("damaged bag") or "no free cell" in got, got
            refused += 1
            continue
        msg = ts.deserialize_cdr(bytes(crafted), OCCUPANCY_GRID)
        expected = np.asarray(msg.data, np.int8).reshape(int(msg.info.height), int(msg.info.width))
        assert np.array_equal(got.data, expected)
        assert got.origin_m == (msg.info.origin.position.x, msg.info.origin.position.y)
    assert refused >= 6


def test_bags_without_crcs_are_read_and_named(bag: Path, tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    messages = _messages(bag)
    for plugin, says in ((StoragePlugin.MCAP, "no CRCs"), (StoragePlugin.SQLITE3, "SQLite3")):
        old = tmp_path / plugin.name.lower()
        with Writer(old, version=8, storage_plugin=plugin) as writer:
            conns = {t: writer.add_connection(t, k, typestore=ts) for t, k in MSG.items()}
            for topic, t, raw in messages:
                writer.write(conns[topic], t, raw)
        assert _same(read_occupancy_grid(old), read_occupancy_grid(bag))
        out = tmp_path / f"{old.name}.yaml"
        result = CliRunner().invoke(app, ["envs", "import", str(old), "--out", str(out)])
        assert result.exit_code == 0, result.output
        assert says in result.output and "damage cannot be detected" in result.output
    storage = tmp_path / "mcap" / "mcap.mcap"
    result = CliRunner().invoke(app, ["info", str(storage)])
    assert result.exit_code == 2 and "a ROS 2 bag's MCAP file" in result.output


@pytest.mark.parametrize("where", ["folder", "storage"])
@pytest.mark.parametrize("command", ["info", "verify"])
def test_info_and_verify_say_a_bag_is_a_bag(bag: Path, where: str, command: str) -> None:
    path = bag if where == "folder" else bag / f"{bag.name}.mcap"
    result = CliRunner().invoke(app, [command, str(path)])
    assert result.exit_code == 2, result.output
    assert "ROS 2 bag" in result.output and "not an explog log" in result.output
    assert "damaged" not in result.output and result.output.strip().count("\n") == 0


def test_a_foreign_mcap_is_named_not_called_damaged(tmp_path: Path) -> None:
    from mcap.writer import Writer

    path = tmp_path / "other.mcap"
    with path.open("wb") as f:
        writer = Writer(f)
        writer.start(profile="x-robot", library="their-logger 1.0")
        schema = writer.register_schema("s", "jsonschema", b"{}")
        channel = writer.register_channel("/a", "json", schema)
        writer.add_message(channel, log_time=1, data=b"{}", publish_time=1)
        writer.finish()
    result = CliRunner().invoke(app, ["info", str(path)])
    assert result.exit_code == 2 and "their-logger 1.0" in result.output
    assert "not an explog log" in result.output


def test_a_damaged_bag_on_the_command_line_is_one_line_and_exit_2(
    bag: Path, tmp_path: Path
) -> None:
    copy = tmp_path / "bag"
    shutil.copytree(bag, copy)
    storage = copy / f"{bag.name}.mcap"
    data = bytearray(storage.read_bytes())
    data[len(data) // 2 : len(data) // 2 + 4096] = bytes(4096)
    storage.write_bytes(bytes(data))
    out = tmp_path / "m.yaml"
    result = CliRunner().invoke(app, ["envs", "import", str(copy), "--out", str(out)])
    assert result.exit_code == 2 and result.output.startswith("explog: error: damaged bag")
    assert result.output.strip().count("\n") == 0 and not out.exists()
