"""``explog run``: one exploration run, written to an MCAP log and a Rerun recording."""

from __future__ import annotations

import signal
import sys
from typing import TYPE_CHECKING

import typer

from explog.app import RunOptionsCommand, app, handles_input_errors
from explorer.errors import InputError

if TYPE_CHECKING:
    from explog.runargs import RunArgs
    from explorer.config import RunConfig
    from recorder.rrd_writer import Live


@app.command(
    "run",
    cls=RunOptionsCommand,
    context_settings={"allow_extra_args": True, "ignore_unknown_options": True},
    add_help_option=False,
)
@handles_input_errors
def run_command(ctx: typer.Context) -> None:
    """Explore one floor plan to the end and print the summary (every RunConfig field is an
    option: explog run --help)."""
    if {"-h", "--help"} & set(ctx.args):
        from explog.runhelp import run_help

        print(run_help(), end="")
        return
    from explog.runargs import parse_run_args

    args = parse_run_args(list(ctx.args))
    from explog.checks import output_folder
    from explog.viewer import NO_DISPLAY, has_display

    weights = args.config.prediction.weights_path if args.config.uses_network else None
    output_folder(args.out, inputs=[args.config.env_path, args.from_log, weights])

    live = server = None
    if args.web and not args.live:
        raise InputError("--web serves a live run to the browser; pass it with --live")
    if args.live:
        if not args.web and not has_display():
            raise InputError(NO_DISPLAY + "; pass --web to serve the run to a browser")
        from explog import viewer
        from recorder.rrd_writer import Live

        address = viewer.WebAddress(args.web_port, args.grpc_port, args.bind)
        if args.web:  # the web viewer process first: a busy port ends here, before any run
            server = viewer.start_web_viewer(address)
            for line in address.announcement():
                print(line, file=sys.stderr)
        live = Live("web" if args.web else "spawn", grpc_port=address.grpc_port, host=address.host)
    try:
        _run_and_report(args, live)
        if server is not None:  # the viewer keeps the streamed run: serve it until Ctrl-C
            print("explog: the run stays served until Ctrl-C", file=sys.stderr)
            viewer.serve_until_interrupted(server)
    finally:
        if server is not None:
            viewer.stop(server)


def _resolution_note(config: RunConfig) -> str | None:
    """The plan's own resolution when it differs from the mapping's (grid plans only)."""
    from explorer.world.floorplan import load_plan
    from explorer.world.gridmap import GridPlan, resolution_note

    plan = load_plan(config.env_path)
    if not isinstance(plan, GridPlan):
        return None
    return resolution_note(plan.source_text, config.mapping.resolution_m)


def _run_and_report(args: RunArgs, live: Live | None) -> None:
    from explog import service
    from explog.fromlog import embedded_plan
    from explog.signals import Interrupted
    from explog.summary import format_summary
    from explorer.records import RunStatus

    out, name = args.out, args.name
    try:
        result = service.run_experiment(
            args.config,
            out,
            name=name,
            rrd=args.rrd,
            snapshots=args.snapshots,
            overwrite=args.overwrite,
            progress=args.progress,
            live=live,
            plan=embedded_plan(args.from_log, args.config),
        )
    except MemoryError:
        raise InputError(
            "the run ran out of memory; use a smaller plan, a coarser --mapping.resolution-m "
            "or a shorter --sensor.max-range-m"
        ) from None
    except OSError as exc:  # a full disk, a folder removed under the run, ...
        where = f" ({exc.filename})" if exc.filename else ""
        raise InputError(f"cannot write the log: {exc.strerror or exc}{where}") from None
    except Interrupted as exc:  # a second signal: the log was still closed, as interrupted
        log = out / (name + ".mcap")
        signame = signal.Signals(exc.signum).name
        if log.is_file():
            print(f"explog: interrupted by {signame}; {log} closed", file=sys.stderr)
        else:  # stopped during start-up, before the log was opened
            print(
                f"explog: interrupted by {signame} before the run began; no log written",
                file=sys.stderr,
            )
        raise typer.Exit(code=128 + exc.signum) from None
    print(format_summary(result))
    note = _resolution_note(args.config)
    if note:
        print(note)
    if result.summary.status is RunStatus.INTERRUPTED:  # SIGINT/SIGTERM: log closed cleanly
        raise typer.Exit(code=130)
