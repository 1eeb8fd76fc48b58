"""``explog info``, ``explog replay`` and ``explog view``: look at a run's logs."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Annotated

import typer

from explog.app import app, handles_input_errors


def describe_log(path: Path) -> str:
    """The text ``explog info`` prints: steps, channels, duration, method, how the run ended."""
    from recorder import read_log

    log = read_log(path)
    cfg = log.start.config
    versions = json.loads(log.metadata.get("package_versions", "{}"))
    if not log.truncated:
        ending = log.status
    elif log.summary is None:
        ending = "truncated (writer killed before its status record)"
    else:
        ending = f"{log.status}, truncated (file cut after its status record)"
    lines = [
        f"log               {log.path}",
        f"status            {ending}",
        f"method            {log.start.method}",
        f"seed              {cfg.get('seed', '?')}",
        f"env               {cfg.get('env_path', '?')}",
        f"decision steps    {len(log.steps)}",
        f"scans             {len(log.scans)}",
        f"duration          {log.end_time_s - log.start_time_s:.1f} s simulated "
        f"({log.start_time_s:.1f} to {log.end_time_s:.1f} s)",
    ]
    if log.summary is not None:
        s = log.summary
        lines += [
            f"exploration time  {s.exploration_time_s:.1f} s",
            f"coverage          {s.coverage:.4f}",
            f"path length       {s.path_length_m:.2f} m",
            f"wall time         {s.wall_time_s:.2f} s",
        ]
    lines += [
        f"metrics           {', '.join(log.start.metrics)}",
        f"schema            {log.start.record_schema_version}",
        f"written by        explog {versions.get('explog', '?')}, "
        f"git {log.metadata.get('git_commit') or 'unknown'}",
        "channels",
    ]
    width = max((len(t) for t in log.channels), default=0)
    for info in log.channels.values():
        lines.append(f"  {info.topic:<{width}}  {info.message_count:>7}  {info.schema_name}")
    return "\n".join(lines)


def rerun_executable() -> list[str]:
    """The Rerun viewer command: the venv's ``rerun`` script, else one on PATH, else the module."""
    beside = Path(sys.executable).parent / "rerun"
    if beside.is_file():
        return [str(beside)]
    found = shutil.which("rerun")
    if found:
        return [found]
    return [sys.executable, "-m", "rerun_cli"]


def viewer_command(recording: Path) -> list[str]:
    return [*rerun_executable(), str(recording)]


def view_log(path: Path, *, dry_run: bool = False) -> list[str]:
    """Open the Rerun viewer on a ``.rrd``, or on an MCAP log replayed to a temporary ``.rrd``.

    Returns the viewer command; with ``dry_run`` only builds it (and still replays an MCAP).
    """
    if not path.is_file():
        raise FileNotFoundError(2, "no such log file", str(path))
    tmp: Path | None = None
    if path.suffix == ".rrd":
        recording = path
    else:
        from recorder import replay_to_rrd

        tmp = Path(tempfile.mkdtemp(prefix="explog-view-"))
        recording = tmp / (path.name.split(".")[0] + ".rrd")
        replay_to_rrd(path, recording)
    command = viewer_command(recording)
    try:
        if not dry_run:
            subprocess.run(command, check=False)  # returns when the viewer window closes
    finally:
        if tmp is not None and not dry_run:
            shutil.rmtree(tmp, ignore_errors=True)
    return command


@app.command("info")
@handles_input_errors
def info_command(
    log: Annotated[Path, typer.Argument(help="An explog MCAP log (.mcap or .mcap.partial).")],
) -> None:
    """Describe a log: steps, channels, duration, method, finished or not."""
    print(describe_log(log))


@app.command("replay")
@handles_input_errors
def replay_command(
    log: Annotated[Path, typer.Argument(help="An explog MCAP log.")],
    rrd: Annotated[Path, typer.Option(help="Rerun recording to write (.rrd).")],
    overwrite: Annotated[bool, typer.Option(help="Replace an existing recording.")] = False,
) -> None:
    """Rebuild a Rerun recording from the MCAP log alone."""
    from recorder import replay_to_rrd

    data = replay_to_rrd(log, rrd, overwrite=overwrite)
    print(f"wrote {rrd} ({len(data.steps)} steps, {len(data.scans)} scans)")


@app.command("view")
@handles_input_errors
def view_command(
    log: Annotated[Path, typer.Argument(help="A .rrd recording or an explog MCAP log.")],
) -> None:
    """Open the Rerun viewer on a recording (an MCAP log is replayed first)."""
    view_log(log)
