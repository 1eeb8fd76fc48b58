"""``explog analyze`` (the full report), ``explog table`` (Table II) and ``explog curves``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from explog.app import app, handles_input_errors
from explorer.errors import InputError


@app.command("table")
@handles_input_errors
def table_command(
    runs: Annotated[Path, typer.Argument(help="Folder searched (recursively) for .mcap logs.")],
    allow_mixed: Annotated[
        bool, typer.Option(help="Pool runs of different code versions, weights or setups.")
    ] = False,
) -> None:
    """Print the exploration-time table (Table II) of the logs under a folder."""
    from explog.checks import log_argument

    log_argument(runs)  # a single file that is not a log: its one-line reason, exit 2
    from explog.summary import print_table

    print_table(runs, allow_mixed=allow_mixed)


@app.command("curves")
@handles_input_errors
def curves_command(
    runs: Annotated[Path, typer.Argument(help="Folder searched (recursively) for .mcap logs.")],
    out: Annotated[
        Path, typer.Option(help="Figure to write: .png, .svg or .pdf (format by suffix).")
    ] = Path("runs/coverage.png"),
    overwrite: Annotated[bool, typer.Option(help="Replace an existing figure.")] = False,
    allow_mixed: Annotated[
        bool, typer.Option(help="Pool runs of different code versions, weights or setups.")
    ] = False,
) -> None:
    """Plot coverage against simulated time (Fig. 5): mean over trials, +- 1 sample std band."""
    from analysis import find_logs, load_frames
    from analysis.aggregate import select_runs
    from analysis.figures import (
        check_figure_path,
        coverage_curves,
        coverage_grid,
        plot_coverage,
        save_figure,
    )
    from explog.summary import report_selection
    from recorder.outputs import check_out

    check_out(out, inputs=[runs])
    check_figure_path(out, overwrite=overwrite)
    find_logs(runs)
    frames = load_frames(runs, ["runs", "coverage"])
    selection = select_runs(frames.runs, allow_mixed=allow_mixed)
    report_selection(selection, runs, "plot")
    fig = plot_coverage(coverage_grid(coverage_curves(frames, selection.counted)))
    print(f"wrote {save_figure(fig, out, overwrite=overwrite)}")


@app.command("analyze")
@handles_input_errors
def analyze_command(
    runs: Annotated[Path, typer.Argument(help="Folder searched (recursively) for .mcap logs.")],
    out: Annotated[Path, typer.Option(help="Report folder (report.md, tables, figures).")],
    overwrite: Annotated[bool, typer.Option(help="Replace files of an existing report.")] = False,
    allow_mixed: Annotated[
        bool, typer.Option(help="Pool runs of different code versions, weights or setups.")
    ] = False,
    cache_dir: Annotated[
        Path | None,
        typer.Option(help="Parquet cache folder (default $EXPLOG_CACHE_DIR or ~/.cache/explog)."),
    ] = None,
    cache: Annotated[bool, typer.Option(help="Use and fill the Parquet cache.")] = True,
    progress: Annotated[bool, typer.Option(help="Show progress bars.")] = True,
    ground_truth: Annotated[
        bool,
        typer.Option(
            help="Add the ground-truth section (realised information of --score-all runs, "
            "calibration, observable coverage; reads every such log once more)."
        ),
    ] = True,
    realised_steps: Annotated[
        bool,
        typer.Option(
            help="With the ground-truth section: also write realised_steps.csv, the agreement "
            "of every step and metric (megabytes for a study)."
        ),
    ] = False,
) -> None:
    """Table II, details, paired statistics, metric comparison and figures, with a report.md
    that embeds the figures and states what was excluded and why."""
    from analysis.report import analyze
    from explog.checks import output_folder

    output_folder(out, inputs=[runs])  # before any log is loaded

    report = analyze(
        runs,
        out,
        overwrite=overwrite,
        allow_mixed=allow_mixed,
        cache_dir=cache_dir,
        use_cache=cache,
        progress=progress,
        ground_truth=ground_truth,
        realised_steps=realised_steps,
    )
    sel = report.selection
    for row in sel.excluded.iter_rows(named=True):
        print(f"excluded {row['log']}: {row['reason']}", file=sys.stderr)
    print(
        f"wrote {len(report.files)} files to {report.out} ({report.logs} logs: "
        f"{len(sel.counted)} counted, {len(sel.excluded)} excluded); see {report.out / 'report.md'}"
    )


def _has_logs(study: Path) -> None:
    """A study folder without logs is one line, before anything is written."""
    from recorder.logfiles import find_logs

    try:
        find_logs(study)
    except InputError:
        raise InputError(
            f"{study}: no logs under this study folder (*.mcap); run the study's sweeps first"
        ) from None


@app.command("study")
@handles_input_errors
def study_command(
    study: Annotated[
        Path,
        typer.Argument(
            help="Study root: headline/, lambda/, offset/, replan/, size/ sweeps (--plan "
            "sensitivity), or the cells of docs/results/why/run_why.sh (--plan why)."
        ),
    ],
    out: Annotated[Path, typer.Option(help="Folder for the results (markdown and CSV).")],
    plan: Annotated[
        str,
        typer.Option(
            help="Which pre-registered plan: sensitivity (docs/results/sensitivity_plan.md) "
            "or why (docs/results/why/plan.md, issue 28)."
        ),
    ] = "sensitivity",
    axes: Annotated[
        str,
        typer.Option(
            help="Comma-separated axes: lambda, criterion, offset, replan, size "
            "(--plan sensitivity only)."
        ),
    ] = "lambda,criterion,offset,replan,size",
    envs: Annotated[
        str,
        typer.Option(help="Comma-separated environments (plan stems; --plan why only)."),
    ] = "env1,env2,env3,env4",
    cache_dir: Annotated[
        Path | None,
        typer.Option(help="Parquet cache folder (default $EXPLOG_CACHE_DIR or ~/.cache/explog)."),
    ] = None,
) -> None:
    """A pre-registered study's results. ``--plan sensitivity`` (docs/method.md section 11):
    per axis value and environment the methods' means, the fastest, and PI_m's paired tests
    against each method; with the headline runs, Table II beside the paper's. ``--plan why``
    (docs/results/why/plan.md): per cell and environment the means, the fastest, PI_m against
    I_n and I_m, the difference-in-differences verdicts and the provenance of every log."""
    from explog.checks import output_folder

    if plan not in ("sensitivity", "why"):
        raise InputError(f"--plan: unknown plan {plan!r}; choose sensitivity or why")
    if plan == "why":
        names = [e.strip() for e in envs.split(",") if e.strip()]
        if not names:
            raise InputError("--envs: name at least one environment")
        if not study.is_dir():
            raise InputError(f"no study folder {study}")
        _has_logs(study)
        output_folder(out, inputs=[study])
        from analysis.why_report import why_report

        files = why_report(study, out, envs=names, cache_dir=cache_dir)
        print(f"wrote {len(files)} files to {out}; see {out / 'results.md'}")
        return
    from analysis.study import AXES, study_report

    names = [a.strip() for a in axes.split(",") if a.strip()]
    unknown = sorted(set(names) - {a.name for a in AXES})
    if unknown:
        raise InputError(f"--axes: unknown axis {', '.join(unknown)}")
    if not study.is_dir():
        raise InputError(f"no study folder {study}")
    _has_logs(study)
    output_folder(out, inputs=[study])
    files = study_report(study, out, axes=names, cache_dir=cache_dir)
    print(f"wrote {len(files)} files to {out}; see {out / 'sensitivity_results.md'}")
