"""Determinism digests, truncated logs, and what read_log refuses."""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from explorer.errors import InputError
from explorer.records import StepRecord
from recorder import RunWriter, read_log, topics
from tests.recorder_fixtures import assert_steps_equal, make_run


def _write(out: Path, records: list) -> Path:
    with RunWriter(out, name="run", rrd=False) as writer:
        for record in records:
            writer.write(record)
    return out / "run.mcap"


def _digests(path: Path) -> dict[str, str]:
    """topic -> sha256 over (topic, log time, payload) of its messages, in file order."""
    hashes: dict[str, hashlib._Hash] = defaultdict(hashlib.sha256)
    with open(path, "rb") as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            h = hashes[channel.topic]
            h.update(channel.topic.encode())
            h.update(message.log_time.to_bytes(8, "little"))
            h.update(message.data)
    return {topic: h.hexdigest() for topic, h in hashes.items()}


def test_same_records_give_same_messages_except_timing(tmp_path: Path) -> None:
    a = _digests(_write(tmp_path / "a", make_run(7, timing_seed=1)))
    b = _digests(_write(tmp_path / "b", make_run(7, timing_seed=2)))
    assert set(a) == set(topics.SCHEMAS)
    for topic in topics.SCHEMAS:
        if topic in topics.NONDETERMINISTIC:
            assert a[topic] != b[topic]  # wall clock differs, and only there
        else:
            assert a[topic] == b[topic], topic
    with open(tmp_path / "a" / "run.mcap", "rb") as f:
        header = make_reader(f).get_header()
    assert header.library == topics.LIBRARY


@pytest.mark.parametrize("fraction", [0.5, 0.9])
def test_truncated_copy_recovers_whole_steps(tmp_path: Path, fraction: float) -> None:
    records = make_run(2, n_steps=8, scans_per_step=4)
    full = _write(tmp_path / "full", records)
    cut = tmp_path / "cut.mcap.partial"
    data = full.read_bytes()
    cut.write_bytes(data[: int(len(data) * fraction)])
    log = read_log(cut)
    assert log.truncated and log.summary is None and log.status == "truncated"
    written = [r for r in records if isinstance(r, StepRecord)]
    assert 0 < len(log.steps) < len(written)
    for a, b in zip(written, log.steps, strict=False):
        assert_steps_equal(a, b)
    assert all(s.sim_time_s <= log.steps[-1].sim_time_s + 1.0 for s in log.scans)


def test_killed_writer_leaves_a_readable_partial(tmp_path: Path) -> None:
    records = make_run(5, n_steps=5, scans_per_step=3)
    writer = RunWriter(tmp_path / "run", rrd=False)
    written = 0
    for record in records[:-1]:
        writer.write(record)
        written += isinstance(record, StepRecord)
        if written == 3:
            break
    # A hard kill now: the file is what the OS has; copy it as it is, then close normally.
    snapshot = tmp_path / "snapshot.mcap.partial"
    shutil.copy(tmp_path / "run" / "run.mcap.partial", snapshot)
    writer.close()
    log = read_log(snapshot)
    assert log.truncated and len(log.steps) == 3  # every step up to the last flush


def test_not_mcap_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "notes.mcap"
    bad.write_text("hello, not a log\n")
    with pytest.raises(InputError, match="not an MCAP file"):
        read_log(bad)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(InputError, match="not an MCAP file"):
        read_log(empty)


def _foreign_mcap(path: Path, metadata: dict[str, str] | None) -> None:
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(library="someone-else")
        if metadata is not None:
            writer.add_metadata(topics.METADATA_NAME, metadata)
        schema = writer.register_schema("x", "jsonschema", b"{}")
        channel = writer.register_channel("/x", "json", schema)
        writer.add_message(channel, log_time=1, publish_time=1, data=b"{}")
        writer.finish()


def test_mcap_without_explog_metadata_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "foreign.mcap"
    _foreign_mcap(path, None)
    with pytest.raises(InputError, match="without explog metadata"):
        read_log(path)


def test_unknown_major_schema_version_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "future.mcap"
    _foreign_mcap(path, {"record_schema_version": "3.0"})
    with pytest.raises(InputError, match="schema version 3.0"):
        read_log(path)


def test_older_schema_is_named_as_such(tmp_path: Path) -> None:
    # Schema 1.0 kept configuration and plan in an unchecked metadata record.
    path = tmp_path / "old.mcap"
    _foreign_mcap(path, {"record_schema_version": "1.0", "config": "{}"})
    with pytest.raises(InputError, match="log schema 1.0 is older than this explog reads"):
        read_log(path)


def test_cli_answers_bad_input_with_one_line_and_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_text("not mcap")
    foreign = tmp_path / "foreign.mcap"
    _foreign_mcap(foreign, None)
    for path in (bad, foreign):
        done = subprocess.run(
            [sys.executable, "-m", "explog", "info", str(path)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert done.returncode == 2
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("explog: error:"), done.stderr
