"""An interrupted run's summary tells the last logged state (docs/method.md 4.6): its frontiers
are those of the last step record written, not an empty set."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from explorer.config import RunConfig
from explorer.records import RunStatus, RunSummary, StepRecord
from explorer.rollout import rollout
from recorder import read_log
from recorder.writer import RunWriter


def _stop_after_steps(records: list[object], n: int) -> Callable[[], bool]:
    return lambda: sum(isinstance(r, StepRecord) for r in records) >= n


def test_interrupted_summary_has_the_last_steps_frontiers(two_rooms_path: Path) -> None:
    config = RunConfig(env_path=str(two_rooms_path), method="I_n", seed=0)
    records: list[object] = []
    for record in rollout(config, should_stop=_stop_after_steps(records, 2)):
        records.append(record)
    summary = records[-1]
    assert isinstance(summary, RunSummary)
    assert summary.status is RunStatus.INTERRUPTED
    last = [r for r in records if isinstance(r, StepRecord)][-1]
    assert last.frontiers.count > 0
    assert summary.frontiers_left == last.frontiers.count
    assert summary.frontier_cells_left == last.frontiers.cells_ij.shape[0]


def test_writer_closed_early_reports_the_last_steps_frontiers(
    two_rooms_path: Path, tmp_path: Path
) -> None:
    """A writer closed before the rollout's summary (a kill) writes its own interrupted
    summary from the last step it wrote."""
    config = RunConfig(env_path=str(two_rooms_path), method="I_n", seed=0)
    writer = RunWriter(tmp_path, rrd=False)
    last = None
    for record in rollout(config):
        if isinstance(record, RunSummary):
            break
        writer.write(record)
        if isinstance(record, StepRecord):
            last = record
            if record.step == 1:
                break
    writer.close()
    assert last is not None
    log = read_log(tmp_path / "run.mcap")
    assert log.summary is not None and log.summary.status is RunStatus.INTERRUPTED
    assert log.summary.frontiers_left == last.frontiers.count > 0
    assert log.summary.frontier_cells_left == last.frontiers.cells_ij.shape[0]
