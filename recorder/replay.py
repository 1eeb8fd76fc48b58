"""Rebuild a Rerun recording from an MCAP log alone (MCAP is the archive; .rrd files are not
stable across Rerun versions), through the same sink a run uses."""

from __future__ import annotations

from pathlib import Path

from explorer.errors import InputError
from recorder.reader import LogData, read_log
from recorder.writer import dispatch


def replay_to_rrd(
    log_path: Path, rrd_path: Path, *, overwrite: bool = False, active_tab: int | None = None
) -> LogData:
    """Write ``rrd_path`` from ``log_path`` (via ``rrd_path.partial``, renamed when complete);
    ``active_tab`` (0-2) is the tab the viewer opens on."""
    rrd_path = Path(rrd_path)
    if rrd_path.suffix != ".rrd":
        raise InputError(f"recording name {rrd_path} must end in .rrd")
    if rrd_path.exists() and not overwrite:
        raise InputError(f"{rrd_path} already exists; choose another name or pass --overwrite")
    log = read_log(log_path)
    from recorder.rrd_writer import RrdSink  # rerun is heavy: import only when used

    rrd_path.parent.mkdir(parents=True, exist_ok=True)
    partial = rrd_path.with_name(rrd_path.name + ".partial")
    sink = RrdSink(partial, active_tab=active_tab)
    try:
        for record in log.records():
            dispatch(sink, record)
    except BaseException:
        sink.close()
        partial.unlink(missing_ok=True)
        raise
    sink.close()
    partial.replace(rrd_path)
    return log
