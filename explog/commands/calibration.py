"""``explog calibration``: is the logged MC-dropout prediction calibrated? (analysis.calibration)

From the logs alone: every logged prediction's mean and variance against the ground truth the
log carries. ``--n-samples 1,2,5,10,20`` also re-predicts every logged step offline with the
run's weights at each n_s (same dropout seeds, the log's map and frontiers; the cells the log
kept), which needs torch and takes the network's time: the logged runs' own n_s is reported
as ``logged``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from explog.app import app, handles_input_errors
from explorer.errors import InputError


def _repredicted(log: Any, gt: Any, n_samples: list[int], predictors: dict[str, Any]) -> dict:
    """Samples of each n_s, re-predicting the log's steps with its weights."""
    from analysis.calibration import Samples, patch_samples
    from explog.service import load_predictor
    from explorer.config import RunConfig
    from explorer.env import seed_streams

    config = RunConfig.from_dict(dict(log.start.config))
    if not config.uses_network:
        return {}
    key = f"{config.prediction.model}:{config.prediction.weights_path}"
    if key not in predictors:
        predictors[key] = load_predictor(config)
    predictor = predictors[key]
    seed = int(seed_streams(config.seed)["dropout"].generate_state(1)[0])
    out: dict[int, list[Samples]] = {n: [] for n in n_samples}
    for st in log.steps:
        if st.prediction is None or st.frontiers.count == 0:
            continue
        for n in n_samples:
            pred = predictor.predict(
                st.log_odds,
                st.observed,
                st.frontiers.centroids_ij,
                seed=seed,
                step=st.step,
                n_samples=n,
            )
            out[n].append(patch_samples(pred, gt, st.observed))
    return {n: Samples.concat(parts) for n, parts in out.items()}


def calibration_report(
    sources: list[Path], out: Path, *, n_samples: list[int] | None = None
) -> list[dict[str, Any]]:
    """Write OUT/calibration.md, calibration.csv, calibration_bins.csv and
    calibration.{png,svg,pdf} (analysis.calibration.write_report); returns the
    summary rows. Logs of the perfect predictor (variance 0) and logs without a prediction are
    skipped with a warning line."""
    from analysis import find_logs
    from analysis.calibration import Samples, calibrate, log_samples, write_report
    from analysis.realised import truth_of
    from explorer.registry import prediction_metrics
    from recorder import read_log

    logs = [p for s in sources for p in find_logs(s)]
    if not logs:
        raise InputError(f"no .mcap logs in {', '.join(map(str, sources))}")
    logged: list[Samples] = []
    again: dict[int, list[Samples]] = {n: [] for n in n_samples or []}
    predictors: dict[str, Any] = {}
    used = 0
    skipped: list[str] = []  # printed only beside a report: else the one error line says it
    for path in logs:
        log = read_log(path)
        source = dict(log.start.config.get("prediction", {})).get("source", "network")
        if source != "network":
            skipped.append(f"{path}: prediction.source={source} (no variance)")
            continue
        if not any(m in prediction_metrics() for m in log.start.metrics):
            method = log.start.config.get("method", "?")
            skipped.append(f"{path}: no logged prediction (method {method} predicts nothing)")
            continue
        try:
            s = log_samples(log)
        except InputError as exc:
            skipped.append(f"{path}: {exc}")
            continue
        if len(s.mean) == 0:
            skipped.append(f"{path}: no logged prediction")
            continue
        used += 1
        logged.append(s)
        if n_samples:
            for n, got in _repredicted(log, truth_of(log.start), n_samples, predictors).items():
                again[n].append(got)
    if not used:
        first = f" ({skipped[0]}" + (f"; {len(skipped) - 1} more)" if len(skipped) > 1 else ")")
        raise InputError(
            "no log with a network prediction among the inputs"
            + (first if skipped else "")
            + "; calibration reads logs of the PI_* methods or --score-all runs with the network"
        )
    for why in skipped:
        print(f"explog: skipped {why}", file=sys.stderr)
    results = {"logged": calibrate(Samples.concat(logged))}
    for n, parts in again.items():
        results[f"n_s={n}"] = calibrate(Samples.concat(parts))
    intro = [
        f"{used} logs; cells: the unknown cells of every predicted area at every decision "
        "step (analysis.calibration)."
    ]
    rows = write_report(results, out, title="Calibration of the MC-dropout prediction", intro=intro)
    return rows


@app.command("calibration")
@handles_input_errors
def calibration_command(
    sources: Annotated[list[Path], typer.Argument(help="Logs or folders of logs.")],
    out: Annotated[Path, typer.Option(help="Report folder.")] = Path("runs/calibration"),
    n_samples: Annotated[
        str, typer.Option(help="Also re-predict at these n_s, e.g. 1,2,5,10,20 (slow).")
    ] = "",
) -> None:
    """Reliability, ECE, Brier, NLL and variance AUROC of the logged predictions."""
    try:
        ns = [int(t) for t in n_samples.split(",") if t.strip()]
    except ValueError:
        raise InputError(f"--n-samples takes comma-separated integers, got {n_samples!r}") from None
    from explorer.validation import check_count

    for n in ns:
        check_count("--n-samples", n, low=1)
    from analysis.calibration import format_row
    from explog.checks import output_folder

    output_folder(out, inputs=sources)
    rows = calibration_report(sources, out, n_samples=ns or None)
    for r in rows:
        print(format_row(r))
    print(f"report: {out / 'calibration.md'}")
