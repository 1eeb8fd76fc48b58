"""MCAP round trip: what RunWriter writes, read_log returns bit for bit."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from explorer.errors import InputError
from explorer.records import RECORD_SCHEMA_VERSION, RunStart, RunSummary, ScanRecord, StepRecord
from recorder import RunWriter, read_log, topics
from recorder.schema import proto_source
from tests.recorder_fixtures import assert_steps_equal, make_run


def _write(out: Path, records: list, **kwargs: object) -> RunWriter:
    writer = RunWriter(out, name="run", rrd=False, **kwargs)  # type: ignore[arg-type]
    try:
        for record in records:
            writer.write(record)
    finally:
        writer.close()
    return writer


def test_round_trip_is_exact(tmp_path: Path) -> None:
    records = make_run(3, n_steps=5, scans_per_step=4)
    _write(tmp_path, records)
    assert (tmp_path / "run.mcap").is_file() and not list(tmp_path.glob("*.partial"))
    log = read_log(tmp_path / "run.mcap")
    start = records[0]
    assert isinstance(start, RunStart)
    assert log.start == start  # config dict, plan text, geometry, metrics, schema version
    steps = [r for r in records if isinstance(r, StepRecord)]
    scans = [r for r in records if isinstance(r, ScanRecord)]
    assert len(log.steps) == len(steps) == 5
    for written, read in zip(steps, log.steps, strict=True):
        assert_steps_equal(written, read)  # timings merged back from their own channel
    assert log.scans == scans
    assert log.summary == records[-1]
    assert log.status == "finished" and not log.truncated

    # records() replays the written order (what replay feeds the Rerun sink).
    def key(r: object) -> tuple[str, float]:
        t = r.sim_time_s if isinstance(r, ScanRecord | StepRecord) else -1.0
        return (type(r).__name__, t)

    assert [key(r) for r in log.records()] == [key(r) for r in records]


def test_special_values_and_empty_step_survive(tmp_path: Path) -> None:
    records = make_run(4, n_steps=3, scans_per_step=2, prediction=False)
    step = records[-2]
    assert isinstance(step, StepRecord) and step.goal is None  # final step: nothing left
    odd = np.array([0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, 1.0], np.float64)
    first = next(r for r in records if isinstance(r, StepRecord) and r.viewpoints.count >= 7)
    values = {**first.viewpoints.values, "I_m": np.resize(odd, first.viewpoints.count)}
    patched = type(first.viewpoints)(
        xy_m=first.viewpoints.xy_m,
        frontier_index=first.viewpoints.frontier_index,
        values=values,
        yaw_index=first.viewpoints.yaw_index,
    )
    records = [replace(r, viewpoints=patched) if r is first else r for r in records]
    _write(tmp_path, records)
    log = read_log(tmp_path / "run.mcap")
    written = [r for r in records if isinstance(r, StepRecord)]
    for a, b in zip(written, log.steps, strict=True):
        assert_steps_equal(a, b)
        assert b.prediction is None
    assert log.steps[-1].goal is None and log.steps[-1].frontiers.count == 0


def test_channels_are_the_documented_ones(tmp_path: Path) -> None:
    _write(tmp_path, make_run(0, n_steps=3, scans_per_step=3))
    log = read_log(tmp_path / "run.mcap")
    assert list(log.channels) == list(topics.SCHEMAS)
    assert {t: c.schema_name for t, c in log.channels.items()} == topics.SCHEMAS
    counts = {t: c.message_count for t, c in log.channels.items()}
    assert counts[topics.STEP] == counts[topics.MAP] == counts[topics.FRONTIERS] == 3
    assert counts[topics.SCAN] == 6 and counts[topics.POSE] == 3
    assert counts[topics.TF] == 6 + 3 + 3  # map -> base_link at scans and steps, + camera
    assert counts[topics.PREDICTION] == counts[topics.PRED_MEAN] == counts[topics.PRED_VARIANCE]
    assert counts[topics.TIMING] == 3 + 1 and counts[topics.STATUS] == 1
    assert log.start.config["seed"] == 0
    assert set(log.provenance["package_versions"]) >= {"numpy", "mcap", "rerun-sdk", "explog"}
    assert {"git_commit", "cpu", "platform"} <= set(log.provenance)
    assert log.start.record_schema_version == RECORD_SCHEMA_VERSION


def test_committed_proto_file_matches_the_schema() -> None:
    committed = Path(__file__).resolve().parents[1] / "recorder" / "schema" / "explog.proto"
    assert committed.read_text() == proto_source()


def test_close_without_summary_writes_interrupted_status(tmp_path: Path) -> None:
    records = make_run(1, n_steps=4, scans_per_step=3)
    _write(tmp_path, records[:-3])  # stop before the last step and the summary
    log = read_log(tmp_path / "run.mcap")
    assert log.status == "interrupted" and not log.truncated
    assert log.summary is not None and log.summary.decision_steps == len(log.steps) == 3
    last_scan = [r for r in records[:-3] if isinstance(r, ScanRecord)][-1]
    assert log.summary.exploration_time_s == last_scan.sim_time_s
    assert log.summary.coverage == last_scan.coverage


def test_close_before_run_start_leaves_nothing(tmp_path: Path) -> None:
    RunWriter(tmp_path, rrd=False).close()
    assert list(tmp_path.iterdir()) == []


def test_existing_run_is_refused_unless_overwrite(tmp_path: Path) -> None:
    records = make_run(0, n_steps=2, scans_per_step=1)
    _write(tmp_path, records)
    with pytest.raises(InputError, match="already exists"):
        RunWriter(tmp_path, rrd=False)
    _write(tmp_path, records, overwrite=True)
    assert read_log(tmp_path / "run.mcap").status == "finished"


def test_writer_rejects_records_out_of_contract(tmp_path: Path) -> None:
    records = make_run(0, n_steps=2, scans_per_step=1)
    writer = RunWriter(tmp_path, rrd=False)
    with pytest.raises(ValueError, match="RunStart"):
        writer.write(records[1])
    writer.write(records[0])
    step = next(r for r in records if isinstance(r, StepRecord))
    writer.write(step)
    with pytest.raises(ValueError, match="follows"):
        writer.write(step)
    summary = records[-1]
    assert isinstance(summary, RunSummary)
    writer.write(replace(summary, decision_steps=1))
    with pytest.raises(ValueError):
        writer.write(step)
    writer.close()
    assert read_log(tmp_path / "run.mcap").status == "finished"


def test_a_failing_recording_does_not_cost_the_log(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from recorder.rrd_writer import RrdSink

    def broken(self: RrdSink) -> None:
        raise OSError("disk full")

    records = make_run(0, n_steps=2, scans_per_step=1)
    writer = RunWriter(tmp_path, rrd=True)
    for record in records:
        writer.write(record)
    real_close = RrdSink.close
    monkeypatch.setattr(RrdSink, "close", broken)
    with pytest.raises(OSError, match="disk full"):
        writer.close()
    assert read_log(tmp_path / "run.mcap").status == "finished"
    assert (tmp_path / "run.rrd.partial").exists() and not (tmp_path / "run.rrd").exists()
    real_close(writer._rrd)  # type: ignore[arg-type]  # let the stream end cleanly


def test_prediction_keeps_only_the_cells_the_prediction_map_reads(tmp_path: Path) -> None:
    from explorer.metrics.prediction_map import decision_layers
    from recorder.codec import encode_prediction, kept_cells

    records = make_run(5, n_steps=3, scans_per_step=1)
    _write(tmp_path, records)
    written = [r for r in records if isinstance(r, StepRecord) and r.prediction is not None]
    read = {s.step: s for s in read_log(tmp_path / "run.mcap").steps}
    assert written
    for step in written:
        assert step.prediction is not None
        msg = encode_prediction(step.step, step.prediction, step.observed)
        kept = kept_cells(step.prediction.offsets_ij, 80, step.observed)
        assert 0 < kept.sum() < kept.size  # some cells are dropped, some kept
        assert len(msg.kept_mean) == len(msg.kept_variance) == 4 * int(kept.sum())
        back = read[step.step]
        # What the metrics read is the same, bit for bit.
        a = decision_layers(step.log_odds, step.observed, step.prediction)
        b = decision_layers(back.log_odds, back.observed, back.prediction)
        assert a.pred_prob is not None and b.pred_prob is not None
        assert a.pred_prob.tobytes() == b.pred_prob.tobytes()
        assert a.pred_var is not None and b.pred_var is not None
        assert a.pred_var.tobytes() == b.pred_var.tobytes()
