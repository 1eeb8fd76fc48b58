"""The text commands print about runs: a run's summary (``run``, ``info``) and Table II with
the runs' provenance (``table``, ``sweep``). Plain functions of records and paths, so that no
command imports another."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from explorer.errors import InputError

if TYPE_CHECKING:
    from analysis.aggregate import Selection
    from explog.service import RunResult
    from explorer.records import RunSummary


def _time(value: float | None, unit: str = "s") -> str:
    return "not reached" if value is None else f"{value:.1f} {unit}"


def _observable(value: float | None) -> str:
    if value is None:
        return "- (not computed: interrupted)"
    return f"{value:.4f} (of the observable free cells)"


def termination_lines(s: RunSummary) -> list[str]:
    """Why the run ended and how it spent its last percent (``explog run`` and ``info``)."""
    e = s.end_game
    reason = str(s.termination) if s.termination is not None else "unknown (no rollout summary)"
    if s.termination_detail:
        reason += f": {s.termination_detail}"
    return [
        f"termination       {reason}",
        f"frontiers left    {s.frontiers_left} ({s.frontier_cells_left} cells)",
        f"time to 90/95/99% {_time(e.time_to_90_s)} / {_time(e.time_to_95_s)} / "
        f"{_time(e.time_to_99_s)}",
        f"after 95%         {_time(e.time_after_95_s)}, {_time(e.distance_after_95_m, 'm')}",
        f"after 99%         {_time(e.time_after_99_s)}, {_time(e.distance_after_99_m, 'm')}, "
        f"{e.decisions_after_99} decisions",
    ]


def format_summary(result: RunResult) -> str:
    s = result.summary
    lines = [
        f"status            {s.status}",
        f"exploration time  {s.exploration_time_s:.1f} s (simulated)",
        f"coverage          {s.coverage:.4f}",
        f"coverage (obs.)   {_observable(s.coverage_observable)}",
        f"decision steps    {s.decision_steps}",
        f"path length       {s.path_length_m:.2f} m",
        *termination_lines(s),
        f"wall time         {s.wall_time_s:.2f} s (logging {result.logging_s:.2f} s)",
        f"log               {result.mcap_path}",
    ]
    if result.rrd_path is not None:
        lines.append(f"recording         {result.rrd_path}")
    return "\n".join(lines)


def report_selection(selection: Selection, runs: Path | list[Path], what: str) -> None:
    """Say on stderr what a table or figure leaves out (warnings, excluded runs); InputError
    when no run is left to ``what``."""
    for line in selection.warnings:
        print(f"explog: warning: {line}", file=sys.stderr)
    for row in selection.excluded.iter_rows(named=True):
        print(f"explog: excluded {row['log']}: {row['reason']}", file=sys.stderr)
    if selection.counted.is_empty():
        raise InputError(f"no run under {runs} ran to its end; nothing to {what}")


def print_table(runs: Path | list[Path], *, allow_mixed: bool = False) -> None:
    """Table II, its details and the runs' provenance on stdout; what was excluded (and
    warnings) on stderr. ``runs``: a folder (searched recursively) or a list of logs."""
    from analysis import find_logs, load_runs
    from analysis.aggregate import exploration_table, select_runs
    from analysis.tables import details, table2

    find_logs(runs)  # InputError for a missing path or a folder without logs
    selection = select_runs(load_runs(runs), allow_mixed=allow_mixed)
    report_selection(selection, runs, "tabulate")
    table = exploration_table(selection.counted)
    text = table2(table)
    print(text.caption)
    print(text.markdown())
    print()
    print(details(table).markdown())
    print()
    print(provenance_lines(selection.counted))


def provenance_lines(counted: Any) -> str:
    """One line per distinct (code version, weights) of the counted runs, with counts: the
    code version is the sha256 of the package sources (the git commit for older logs)."""
    lines = ["provenance of the counted runs (code version = source sha256, weights sha256):"]
    groups = counted.group_by("code_version", "weights").len().sort("code_version", "weights")
    for code, weights, n in groups.iter_rows():
        lines.append(f"  {n} runs: code {code[:16] or 'unknown'}, weights {weights[:16] or '-'}")
    return "\n".join(lines)
