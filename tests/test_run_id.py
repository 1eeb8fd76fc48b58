"""Issue 26 case 1: every step and status carries the run id; a description or provenance
spliced in from another log is refused as damaged, in a cut log too."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from explog.cli import app
from explorer.errors import InputError
from explorer.records import RECORD_SCHEMA_VERSION
from recorder import RunWriter, read_log, topics
from recorder.provenance import has_run_id, run_id
from tests.recorder_fixtures import make_run
from tests.reliability.damage import regions

runner = CliRunner()


def _write(out: Path, seed: int, **kwargs: object) -> Path:
    with RunWriter(out, name="run", rrd=False) as writer:
        for record in make_run(seed, n_steps=4, scans_per_step=2, timing_seed=0, **kwargs):  # type: ignore[arg-type]
            writer.write(record)
    return out / "run.mcap"


@pytest.fixture(scope="module")
def two_logs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("runid")
    return _write(root / "a", 3), _write(root / "b", 4)


def _attachment(data: bytes, name: str) -> tuple[int, int]:
    for region in regions(data):
        if region.name == "attachment" and name.encode() in data[region.start : region.end]:
            return region.start, region.end
    raise AssertionError(name)


def splice(into: Path, source: Path, name: str, *, cut: float | None) -> bytes:
    """``into`` with attachment ``name`` taken whole from ``source`` (its CRC valid), cut to
    the fraction ``cut`` of its length (None: kept complete)."""
    a, b = into.read_bytes(), source.read_bytes()
    a0, a1 = _attachment(a, name)
    b0, b1 = _attachment(b, name)
    spliced = a[:a0] + b[b0:b1] + a[a1:]
    if cut is not None:
        spliced = spliced[: int(len(spliced) * cut)]
    return spliced


def test_every_step_and_status_carries_the_run_id(two_logs: tuple[Path, Path]) -> None:
    log = read_log(two_logs[0])
    assert log.start.record_schema_version == RECORD_SCHEMA_VERSION
    assert has_run_id(log.start.record_schema_version)
    assert log.provenance["run_id"] == run_id(log.start).hex()
    assert run_id(log.start) != run_id(read_log(two_logs[1]).start)


@pytest.mark.parametrize("name", topics.ATTACHMENTS)
@pytest.mark.parametrize("cut", [None, 0.6, 0.8, 0.95])
def test_a_spliced_description_is_damage(
    two_logs: tuple[Path, Path], tmp_path: Path, name: str, cut: float | None
) -> None:
    path = tmp_path / "spliced.mcap.partial"
    path.write_bytes(splice(two_logs[0], two_logs[1], name, cut=cut))
    with pytest.raises(InputError, match="damaged"):
        read_log(path)
    for command in ("info", "verify", "replay", "reproduce"):  # reproduce: no tolerance mode
        args = [command, str(path)] + (
            ["--rrd", str(tmp_path / "x.rrd")] if command == "replay" else []
        )
        result = runner.invoke(app, args)
        assert result.exit_code == 2, (command, result.output)
        assert "damaged" in result.output and len(result.output.strip().splitlines()) == 1


def test_a_cut_log_with_its_own_description_reads(
    two_logs: tuple[Path, Path], tmp_path: Path
) -> None:
    data = two_logs[0].read_bytes()
    path = tmp_path / "cut.mcap.partial"
    path.write_bytes(data[: int(len(data) * 0.8)])
    log = read_log(path)
    assert log.truncated and log.steps


def test_older_minor_without_run_id_still_reads() -> None:
    # tests/data/schema_2_0.mcap: make_run(3, n_steps=3, scans_per_step=2, prediction=False)
    # written by the tree before the run id (record schema 2.0).
    log = read_log(Path(__file__).parent / "data" / "schema_2_0.mcap")
    assert log.start.record_schema_version == "2.0" and len(log.steps) == 3
    assert log.complete and "run_id" not in log.provenance


def test_schema_2_1_reads_without_the_2_2_additions() -> None:
    """A 2.1 log (before coverage_observable, /prediction/areas and per-scan ranges) reads:
    its status has no coverage_observable (None, not the proto default 0), and analysis
    computes one from the log's plan."""
    from analysis.observable import log_coverage_observable

    log = read_log(Path(__file__).parent / "data" / "schema_2_1.mcap")
    assert log.start.record_schema_version == "2.1" and log.complete
    assert log.summary is not None and log.summary.coverage_observable is None
    assert topics.PRED_AREAS not in log.channels
    assert all(s.ranges_m is None for s in log.scans)
    assert log_coverage_observable(log) == 1.0


def test_a_2_1_log_reproduces_across_the_schema_bump() -> None:
    """The 2.1 reference log re-simulated by this explog (which writes 2.2): the records are
    compared field by field on what both formats hold, so the status's coverage_observable,
    which a 2.1 log cannot hold, is not a difference."""
    result = CliRunner().invoke(
        app, ["reproduce", str(Path(__file__).parent / "data" / "schema_2_1.mcap")]
    )
    assert result.exit_code == 0, result.output
    assert "reproduced" in result.output and "bit for bit" in result.output
