"""``explog info``, ``explog replay`` and ``explog view``: look at a run's logs."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any

import typer

from explog.app import app, handles_input_errors
from explog.viewer import DEFAULT_BIND, DEFAULT_GRPC_PORT, DEFAULT_WEB_PORT, WebAddress


def describe_log(path: Path, *, observable: bool = False) -> str:
    """The text ``explog info`` prints: steps, channels, duration, method, how the run ended;
    the coverage of the observable free cells as the run recorded it (schema 2.2 on), or for
    an older log with ``observable`` computed (analysis.observable: ray casting over the plan,
    so it loads the compiled kernels and takes seconds)."""
    from explog.branch import branch_lines
    from explog.summary import termination_lines
    from recorder import read_log

    log = read_log(path)
    cfg = log.start.config
    versions = dict(log.provenance.get("package_versions") or {})
    if not log.truncated:
        ending = log.status
    elif log.summary is None:
        ending = "truncated (writer killed before its status record)"
    else:
        ending = f"{log.status}, truncated (file cut after its status record)"
    from explorer.world.gridmap import resolution_note

    note = resolution_note(log.start.plan_json, log.start.geometry.resolution_m)
    lines = [
        f"log               {log.path}",
        f"status            {ending}",
        f"method            {log.start.method}",
        f"seed              {cfg.get('seed', '?')}",
        f"env               {cfg.get('env_path', '?')}",
        *([note] if note else []),
        *_prediction_lines(cfg, log.start.method),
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
            f"coverage (obs.)   {_observable(log, compute=observable)}",
            f"path length       {s.path_length_m:.2f} m",
            *termination_lines(s),
            f"wall time         {s.wall_time_s:.2f} s",
        ]
    lines += [
        f"metrics           {', '.join(log.start.metrics)}",
        f"schema            {log.start.record_schema_version}",
        f"written by        explog {versions.get('explog', '?')}, "
        f"git {log.provenance.get('git_commit') or 'unknown'}",
        *branch_lines(dict(log.start.provenance)),
        "channels",
    ]
    width = max((len(t) for t in log.channels), default=0)
    for info in log.channels.values():
        lines.append(f"  {info.topic:<{width}}  {info.message_count:>7}  {info.schema_name}")
    return "\n".join(lines)


def _prediction_lines(cfg: Mapping[str, Any], method: str) -> list[str]:
    """The predictor a run used (none for a run without prediction)."""
    from explorer import registry

    if not (cfg.get("score_all") or method in registry.prediction_metrics()):
        return []
    pred = dict(cfg.get("prediction") or {})
    source = pred.get("source", "network")
    if source != "network":
        return [f"prediction        {source} (no network)"]
    model = pred.get("model", "cpu")
    k = int(pred.get("mc_dropout_blocks", 5))
    blocks = "every decoder block" if k >= 5 else f"the last {k} decoder block(s)"
    return [
        f"prediction        model {model}: {pred.get('weights_path', '?')}, "
        f"n_s {pred.get('n_samples', '?')}, MC dropout in {blocks}"
    ]


def _observable(log, *, compute: bool) -> str:  # type: ignore[no-untyped-def]
    """coverage_observable of the log: its summary's (schema 2.2 on), else computed with
    ``compute`` (analysis.observable), else why there is none."""
    recorded = log.summary.coverage_observable
    if recorded is not None:
        return f"{recorded:.4f} of the free cells some reachable pose can see (end of run)"
    if not compute:
        return "- (pass --observable)"
    from analysis.observable import log_coverage_observable

    value = log_coverage_observable(log)
    if value is None:
        return "- (no decision step or no plan in the log)"
    return f"{value:.4f} of the free cells some reachable pose can see (last step's map)"


WebPort = Annotated[
    int, typer.Option(help="Port of the web viewer (HTTP) with --web.", show_default=True)
]
GrpcPort = Annotated[
    int, typer.Option(help="Port of the gRPC stream the web viewer reads, with --web.")
]
Bind = Annotated[
    str,
    typer.Option(
        help="Address the web viewer and its stream listen on (0.0.0.0: every one; off "
        "loopback a warning: the ports are unauthenticated)."
    ),
]


@app.command("info")
@handles_input_errors
def info_command(
    log: Annotated[Path, typer.Argument(help="An explog MCAP log (.mcap or .mcap.partial).")],
    observable: Annotated[
        bool,
        typer.Option(
            help="For a log before schema 2.2 (which records it), compute the coverage of the "
            "free cells some reachable pose can see (seconds: it casts rays over the plan)."
        ),
    ] = False,
) -> None:
    """Describe a log: steps, channels, duration, method, finished or not."""
    print(describe_log(log, observable=observable))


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
    if not data.complete:
        print(
            f"note: {log} is truncated (its writer was killed); the recording holds its "
            f"{len(data.steps)} whole steps",
        )


@app.command("view")
@handles_input_errors
def view_command(
    log: Annotated[Path, typer.Argument(help="A .rrd recording or an explog MCAP log.")],
    web: Annotated[
        bool,
        typer.Option(
            help="Serve it to the Rerun web viewer (http://127.0.0.1:9090 by default) instead "
            "of opening a window; runs until Ctrl-C."
        ),
    ] = False,
    web_port: WebPort = DEFAULT_WEB_PORT,
    grpc_port: GrpcPort = DEFAULT_GRPC_PORT,
    bind: Bind = DEFAULT_BIND,
) -> None:
    """Open the Rerun viewer on a recording (an MCAP log is replayed first). Without a display
    (and without --web) it says so and exits with code 2; with --web a busy port does too."""
    from explog.viewer import view_log

    view_log(log, web=web, address=WebAddress(web_port, grpc_port, bind))
