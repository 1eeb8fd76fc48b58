"""The run service: the one place that turns a configuration into a runnable run and runs it.

Every command and benchmark that runs the rollout (``run``, ``sweep``, ``reproduce``,
``bench``) comes through here, importing this module inside its function (so that
``explog --help`` stays cheap):

1. :func:`prepare_run` resolves what the run needs: the plan, the weights file (its path
   resolved once, by :func:`weights_file`), the predictor (which hashes the bytes it is built
   from, once), and the provenance of :mod:`explog.provenance`, whose ``weights_sha256`` is
   the predictor's own hash, not a second read of the file. The rollout takes the same hash
   from the predictor (``RunStart.inputs``).
2. :func:`open_writer` picks the sink: inline, in a child process, or live to a viewer.
3. :func:`run_experiment` runs the rollout into the writer, the provenance in its RunStart,
   and closes the writer whatever happens.

Heavy modules (numpy, numba, torch, the recorder) are imported inside the functions.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from explorer.config import RunConfig, with_values
from explorer.errors import InputError

if TYPE_CHECKING:
    from explog.progress import RunProgress
    from explorer.prediction.infer import Predictor
    from explorer.records import RunSummary
    from explorer.world.floorplan import Plan
    from recorder import BackgroundRunWriter, RunWriter
    from recorder.rrd_writer import Live


@dataclass(frozen=True)
class RunResult:
    """What one run produced."""

    summary: RunSummary
    mcap_path: Path
    rrd_path: Path | None
    logging_s: float  # wall time spent in the writers


@dataclass(frozen=True)
class RunInputs:
    """Everything a run needs besides its writer, resolved once (:func:`prepare_run`)."""

    config: RunConfig
    plan: Plan
    predictor: Predictor | None
    provenance: Mapping[str, str] = field(default_factory=dict)
    """The hashes of :func:`explog.provenance.run_provenance` (+ git commit) for the log."""


def build_config(
    env: Path | str,
    method: str = "I_m",
    seed: int = 0,
    *,
    score_all: bool = False,
    weights: Path | None = None,
    **values: Any,
) -> RunConfig:
    """A RunConfig for a plan (for code and tests; the CLI parses into RunConfig directly).

    ``values`` are further fields by dotted name with dots as ``__``
    (``planner__time_cap_s=60``). Validation errors are InputError.
    """
    fields = {name.replace("__", "."): value for name, value in values.items()}
    if weights is not None:
        fields["prediction.weights_path"] = str(weights)
    config = RunConfig(env_path=str(env), method=method, seed=seed, score_all=score_all)
    return with_values(config, fields)


def weights_file(config: RunConfig) -> Path | None:
    """The weights file the run loads (resolved like every shipped data path), or None when
    the run does not use the network (no prediction, or the ground truth's). The configuration
    keeps the path as written."""
    if not config.uses_network:
        return None
    from explorer.paths import resolve_data_path

    return resolve_data_path(config.prediction.weights_path)


def expected_provenance(
    config: RunConfig, *, source_roots: tuple[Path, ...] | None = None
) -> dict[str, str]:
    """The provenance a run of ``config`` would record, without loading the model (the weights
    file is hashed, cached by path, size and mtime): what a sweep compares a marker with."""
    from explog.provenance import run_provenance, weights_file_sha256

    return run_provenance(
        config,
        source_roots=source_roots,
        weights_sha256=weights_file_sha256(weights_file(config)),
    )


def load_predictor(config: RunConfig, *, weights: Path | None = None) -> Predictor | None:
    """The prediction model, when the run needs it (torch is imported only then).

    ``weights``: the resolved file (default: :func:`weights_file`). The predictor's
    ``weights_sha256`` is the sha256 of the bytes it was built from.
    """
    path = weights if weights is not None else weights_file(config)
    if path is None:
        return None
    import torch

    from explorer.prediction.infer import Predictor

    torch.set_num_threads(1)  # docs/method.md section 9: one compute thread per run
    return Predictor.load(
        path, device=config.prediction.device, mc_blocks=config.prediction.mc_dropout_blocks
    )


def prepare_run(
    config: RunConfig,
    *,
    plan: Plan | None = None,
    provenance: Mapping[str, str] | None = None,
    source_roots: tuple[Path, ...] | None = None,
) -> RunInputs:
    """Load the plan and the predictor and compute the provenance (module docstring, 1).

    ``provenance`` given (a sweep computed it to key the run) is used as it is.
    """
    from explog.provenance import run_provenance
    from explorer.world.floorplan import load_plan

    plan = plan if plan is not None else load_plan(config.env_path)
    predictor = load_predictor(config)
    weights_pin = getattr(predictor, "weights_pin", "")
    if provenance is None:
        weights_sha256 = predictor.weights_sha256 if predictor is not None else ""
        provenance = run_provenance(
            config,
            source_roots=source_roots,
            weights_sha256=weights_sha256,
            weights_pin=weights_pin,
        )
    elif weights_pin:  # the caller's hashes, and what the loading checked
        provenance = {**provenance, "weights_pin": weights_pin}
    return RunInputs(config, plan, predictor, dict(provenance))


def open_writer(
    out_dir: Path,
    *,
    name: str = "run",
    rrd: bool = True,
    overwrite: bool = False,
    background: bool = True,
    live: Live | None = None,
) -> RunWriter | BackgroundRunWriter:
    """The run's sink: ``live`` streams to a viewer (inline, so that a served stream lives in
    this process); else a child process writes (``background``), or this one."""
    from recorder import BackgroundRunWriter, RunWriter

    if live is not None:
        return RunWriter(out_dir, name=name, rrd=True, overwrite=overwrite, live=live)
    writer_type = BackgroundRunWriter if background else RunWriter
    return writer_type(out_dir, name=name, rrd=rrd, overwrite=overwrite)


def run_experiment(
    run: RunConfig | RunInputs,
    out_dir: Path,
    *,
    name: str = "run",
    rrd: bool = True,
    snapshots: bool = True,
    overwrite: bool = False,
    progress: bool = False,
    background: bool = True,
    live: Live | None = None,
    provenance: Mapping[str, str] | None = None,
    plan: Plan | None = None,
) -> RunResult:
    """Explore and write ``out_dir/NAME.mcap`` (+ ``NAME.rrd``).

    ``run``: a configuration (prepared here, with ``provenance`` if given) or the
    :class:`RunInputs` of :func:`prepare_run`. ``background`` writes the logs in a child
    process (on another core); sweeps, whose parallelism already comes from processes, write
    inline. ``live`` also streams the recording to a Rerun viewer (then the writer runs
    inline). ``plan`` (the plan embedded in the log of ``--from``) is explored instead of
    loading ``config.env_path``. ``snapshots``: each decision's state snapshot goes into the
    log (:mod:`explorer.snapshot`; ``explog branch`` restores it). A run that fails (an
    exception other than an interrupt) leaves nothing under its final names, and an older
    run there (``overwrite``) untouched; one that fails before writing anything leaves no
    folder behind (docs/method.md section 9.4).
    """
    from explog.signals import stop_on_signals
    from recorder.writer import missing_folders, remove_empty

    created = missing_folders(out_dir)
    try:
        with stop_on_signals() as stop:
            if isinstance(run, RunInputs):
                inputs = run
            else:
                inputs = prepare_run(run, plan=plan, provenance=provenance)
            writer = open_writer(
                out_dir,
                name=name,
                rrd=rrd,
                overwrite=overwrite,
                background=background,
                live=live,
            )
            return _explore(inputs, writer, stop, progress=progress, rrd=rrd, snapshots=snapshots)
    except BaseException:
        remove_empty(created)
        raise


def _explore(  # type: ignore[no-untyped-def]
    inputs: RunInputs,
    writer: RunWriter | BackgroundRunWriter,
    stop,
    *,
    progress: bool,
    rrd: bool,
    snapshots: bool = True,
) -> RunResult:
    """The rollout loop, writing every record; the writer is closed whatever happens."""
    import dataclasses

    from explorer.records import RunStart, RunSummary
    from explorer.rollout import rollout

    config = inputs.config
    summary: RunSummary | None = None
    logging_s = 0.0
    bar = _progress(config, progress)
    keep = False  # a run that fails leaves nothing under its final names
    try:
        for record in rollout(
            config,
            plan=inputs.plan,
            predictor=inputs.predictor,
            should_stop=stop,
            snapshots=snapshots,
        ):
            if isinstance(record, RunStart):
                record = dataclasses.replace(record, provenance=dict(inputs.provenance))
            t0 = time.perf_counter()
            writer.write(record)
            logging_s += time.perf_counter() - t0
            if bar is not None:
                bar.update(record)
            if isinstance(record, RunSummary):
                summary = record
        keep = True
    except KeyboardInterrupt:  # a second SIGINT/SIGTERM: the log is closed as interrupted
        keep = True
        raise
    finally:
        stop.hard_stop = False  # a further signal must not cut the close in half
        if bar is not None:
            bar.close()
        writer.close(keep=keep)
    if summary is None:
        raise RuntimeError("the rollout ended without its summary")
    return RunResult(summary, writer.mcap_path, writer.rrd_path if rrd else None, logging_s)


def _progress(config: RunConfig, enabled: bool) -> RunProgress | None:
    if not enabled:
        return None
    from explog.progress import RunProgress

    return RunProgress(config.method, config.planner.time_cap_s)


def resolve_weights(config: RunConfig, weights: Path | None) -> RunConfig:
    """The configuration with the weights file to load (``weights`` overrides the log's)."""
    from explorer.paths import resolve_data_path

    path = resolve_data_path(weights if weights is not None else config.prediction.weights_path)
    if not path.is_file():
        raise InputError(
            f"weights file {path} not found; pass --weights with the file the run used"
        )
    return dataclasses.replace(
        config, prediction=dataclasses.replace(config.prediction, weights_path=str(path))
    )
