"""``explog dataset build|info``, ``explog train``, ``explog evaluate-model``: the map predictor.

Each command parses its options and calls a plain function of ``explorer.prediction``.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Annotated

import typer

from explog.app import app, handles_input_errors
from explorer.errors import InputError
from explorer.paths import SHIPPED_WEIGHTS, resolve_data_path

DEFAULT_WEIGHTS = Path(SHIPPED_WEIGHTS)  # resolved in the project, from any folder

dataset_app = typer.Typer(
    help="Build and inspect the map-prediction training data.", rich_markup_mode=None
)
app.add_typer(dataset_app, name="dataset")


def _one_thread() -> None:
    # One compute thread per process unless the user set otherwise (docs/method.md section 9).
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


@dataset_app.command("build")
@handles_input_errors
def dataset_build(
    out: Annotated[Path, typer.Option(help="Dataset directory (resumable).")] = Path(
        "cache/dataset"
    ),
    train_plans: Annotated[int, typer.Option(help="Plans in the training split.")] = 1766,
    val_plans: Annotated[int, typer.Option(help="Plans in the validation split.")] = 177,
    test_plans: Annotated[int, typer.Option(help="Plans in the test split.")] = 100,
    samples_per_plan: Annotated[int, typer.Option(help="Crop pairs kept per plan.")] = 10,
    first_seed: Annotated[int, typer.Option(help="Seed of the first generated plan.")] = 100_000,
    workers: Annotated[int, typer.Option(help="Worker processes.")] = 2,
    plans: Annotated[
        Path | None,
        typer.Option(
            help="Explore every plan of this folder (HouseExpo JSON or map_server YAML) "
            "instead of generated ones; all go to --plans-split."
        ),
    ] = None,
    plans_split: Annotated[str, typer.Option(help="Split of the --plans plans.")] = "test",
    runs_per_plan: Annotated[
        int, typer.Option(help="Runs (seeds 0..) per --plans plan, for more crops.")
    ] = 1,
) -> None:
    """Explore plans with I_n and store crop pairs (frontier x step) for training and Table I.

    With --plans, use e.g. --samples-per-plan 1000 to keep every crop of each run."""
    from explog.checks import output_folder
    from explorer.training.builder import build_dataset
    from explorer.training.dataset import DatasetConfig, read_manifest
    from explorer.validation import check_count

    check_count("--workers", workers, low=1)
    check_count("--runs-per-plan", runs_per_plan, low=1)
    output_folder(out, inputs=[plans])  # the root is resumable: never deleted
    _one_thread()
    config = DatasetConfig(
        out_dir=str(out),
        first_seed=first_seed,
        train_plans=train_plans,
        val_plans=val_plans,
        test_plans=test_plans,
        samples_per_plan=samples_per_plan,
        plans_dir=None if plans is None else str(plans),
        plans_split=plans_split,
        runs_per_plan=runs_per_plan,
    )
    manifest = build_dataset(config, workers=workers)
    print(f"{manifest}: {json.dumps(read_manifest(out)['totals'])}")


@dataset_app.command("info")
@handles_input_errors
def dataset_info(
    out: Annotated[Path, typer.Option(help="Dataset directory.")] = Path("cache/dataset"),
) -> None:
    """Print the sample counts of each split."""
    from explorer.training.dataset import read_manifest

    manifest = read_manifest(out)
    plans = manifest["plans"]
    print(f"{out}: {len(plans)} plans, samples {json.dumps(manifest['totals'])}")


@app.command("train")
@handles_input_errors
def train_command(
    config: Annotated[str, typer.Option(help="Named configuration: cpu or paper.")] = "cpu",
    data: Annotated[Path, typer.Option(help="Dataset directory.")] = Path("cache/dataset"),
    run_dir: Annotated[
        Path | None, typer.Option(help="Checkpoints and log (default cache/train/CONFIG).")
    ] = None,
    out: Annotated[Path | None, typer.Option(help="Final weights file.")] = None,
    device: Annotated[str, typer.Option(help="cpu, cuda or auto.")] = "auto",
    threads: Annotated[int, typer.Option(help="torch compute threads.")] = 1,
    epochs: Annotated[int | None, typer.Option(help="Override the configuration's epochs.")] = None,
    seed: Annotated[int, typer.Option(help="Training seed.")] = 0,
    fresh: Annotated[bool, typer.Option(help="Ignore an existing checkpoint.")] = False,
) -> None:
    """Train the U-Net (resumes from the run directory's checkpoint)."""
    import dataclasses

    from explorer.prediction.configs import preset
    from explorer.training.train import train

    _one_thread()
    exp = preset(config)
    tc = dataclasses.replace(exp.train, seed=seed, epochs=epochs or exp.train.epochs)
    exp = dataclasses.replace(exp, train=tc)
    run = run_dir or Path("cache/train") / config
    weights = out or Path(f"cache/train/{config}/unet_{config}.safetensors")
    result = train(
        exp,
        data_dir=data,
        run_dir=run,
        weights_out=weights,
        device=device,
        threads=threads,
        resume=not fresh,
        log=lambda line: print(line, file=sys.stderr, flush=True),
    )
    if result is None:
        raise typer.Exit(code=1)
    print(
        f"{result.weights_path}: best epoch {result.best_epoch} of {result.epochs_done}, "
        f"val loss {result.best_val_loss:.4f}, training time {result.train_time_s / 60:.1f} min"
    )


@app.command("evaluate-model")
@handles_input_errors
def evaluate_model_command(
    weights: Annotated[Path, typer.Option(help="safetensors weights file.")] = DEFAULT_WEIGHTS,
    model: Annotated[
        str | None,
        typer.Option(
            help="Named prediction models to score side by side, comma-separated (cpu, fast): "
            "each with its own weights, n_s and MC-dropout blocks (instead of --weights and "
            "--n-samples)."
        ),
    ] = None,
    data: Annotated[
        list[Path] | None,
        typer.Option(help="Dataset directory; repeat for a table per dataset."),
    ] = None,
    split: Annotated[str, typer.Option(help="train, val or test.")] = "test",
    n_samples: Annotated[int, typer.Option(help="MC-dropout passes n_s.")] = 10,
    seed: Annotated[int, typer.Option(help="Seed of the dropout masks.")] = 0,
    device: Annotated[str, typer.Option(help="cpu, cuda or auto.")] = "cpu",
    threads: Annotated[int, typer.Option(help="torch compute threads.")] = 1,
    json_out: Annotated[Path | None, typer.Option("--json", help="Also write JSON.")] = None,
    card: Annotated[
        Path | None,
        typer.Option(help="Also write the model card (e.g. datasets/models/MODEL_CARD.md)."),
    ] = None,
    calibration: Annotated[
        Path | None,
        typer.Option(
            help="Also write the calibration report of the split into this folder: reliability, "
            "ECE, Brier, NLL, variance AUROC at n_s 1, 2, 5, 10, 20 (analysis.calibration)."
        ),
    ] = None,
    calibration_limit: Annotated[
        int | None, typer.Option(help="With --calibration: only the split's first N samples.")
    ] = None,
) -> None:
    """Print Table I (paper's row first) for a weights file, or for several named models side
    by side (--model cpu,fast), on each dataset split given."""
    import torch

    if calibration is not None and calibration.exists() and not calibration.is_dir():
        raise InputError(f"--calibration {calibration} is a file, not a folder")
    if calibration_limit is not None and calibration_limit < 1:
        raise InputError(f"--calibration-limit must be >= 1, got {calibration_limit}")
    from explorer.validation import check_count

    check_count("--n-samples", n_samples, low=1)
    _one_thread()
    torch.set_num_threads(threads)
    datas = data or [Path("cache/dataset")]
    if calibration is not None and (model is not None or len(datas) > 1):
        raise InputError(
            "--calibration takes one weights file (--weights, not --model) and one --data"
        )
    if model is None:
        _evaluate_weights(
            weights,
            datas[0],
            split,
            n_samples,
            seed,
            device,
            threads,
            json_out,
            card,
            calibration=calibration,
            calibration_limit=calibration_limit,
        )
        for extra in datas[1:]:
            _evaluate_weights(weights, extra, split, n_samples, seed, device, threads, None, None)
        return
    if card is not None:
        raise InputError("--card writes one weights file's card: use it with --weights")
    names = [m.strip() for m in model.split(",") if m.strip()]
    report = evaluate_models(names, datas, split=split, seed=seed, device=device, threads=threads)
    print(report.text)
    if json_out is not None:
        json_out.write_text(json.dumps(report.data, indent=1) + "\n")


class ModelsReport:
    """Table I of several named models on several datasets (text and JSON)."""

    def __init__(self, text: str, data: dict) -> None:  # type: ignore[type-arg]
        self.text = text
        self.data = data


def evaluate_models(
    names: list[str],
    datas: list[Path],
    *,
    split: str = "test",
    seed: int = 0,
    device: str = "cpu",
    threads: int = 1,
    progress: bool = True,
    with_latency: bool = True,
) -> ModelsReport:
    """Score named prediction models (explorer.config.PREDICTION_MODELS) on each dataset's
    split with the same dropout seed; one Table I per dataset, a row per model."""
    import dataclasses

    from explorer.config import DECODER_BLOCKS, PREDICTION_MODELS
    from explorer.prediction.infer import Predictor
    from explorer.training.evaluate import evaluate_model, format_tables
    from explorer.training.latency import inference_benchmark

    unknown = [n for n in names if n not in PREDICTION_MODELS]
    if unknown or not names:
        raise InputError(
            f"--model takes names among {', '.join(PREDICTION_MODELS)}, got {','.join(names)!r}"
        )
    lines: list[str] = []
    data: dict = {}  # type: ignore[type-arg]
    latency: dict[str, tuple[float, float]] = {}
    for name in names:
        spec = PREDICTION_MODELS[name]
        path = resolve_data_path(spec.weights_path)
        if with_latency:
            predictor = Predictor.load(path, device=device, mc_blocks=spec.mc_dropout_blocks)
            bench = inference_benchmark(
                predictor=predictor, n_samples=spec.n_samples, with_naive=False, threads=threads
            )
            latency[name] = (bench.fast_one_ms, bench.fast_batch_ms)
        blocks = (
            "all 5"
            if spec.mc_dropout_blocks == DECODER_BLOCKS
            else f"the last {spec.mc_dropout_blocks}"
        )
        lines.append(
            f"{name}: {spec.weights_path}, n_s = {spec.n_samples}, MC dropout in {blocks} "
            "decoder block(s)"
        )
    for d in datas:
        named = []
        for name in names:
            spec = PREDICTION_MODELS[name]
            table = evaluate_model(
                resolve_data_path(spec.weights_path),
                d,
                split=split,
                n_samples=spec.n_samples,
                seed=seed,
                device=device,
                progress=progress,
                with_latency=False,
                mc_blocks=spec.mc_dropout_blocks,
            )
            if name in latency:
                table = dataclasses.replace(
                    table, latency_one_ms=latency[name][0], latency_batch8_ms=latency[name][1]
                )
            named.append((name, table))
            data.setdefault(str(d), {})[name] = dataclasses.asdict(table)
        first = named[0][1]
        lines += [
            "",
            f"Table I on {d} [{split}], {first.n_samples} samples, "
            f"{first.n_unknown_cells} unknown area cells, dropout seed {seed}",
            format_tables(named),
        ]
    if latency:
        lines += [
            "",
            f"latency: this CPU, {threads} thread(s), best of 5 (wall; load not controlled)",
        ]
    return ModelsReport("\n".join(lines), data)


def _evaluate_weights(
    weights: Path,
    data: Path,
    split: str,
    n_samples: int,
    seed: int,
    device: str,
    threads: int,
    json_out: Path | None,
    card: Path | None,
    *,
    calibration: Path | None = None,
    calibration_limit: int | None = None,
) -> None:
    """Table I of one weights file on one dataset (and its card, and its calibration)."""
    import dataclasses

    from explorer.prediction.weights import load_weights
    from explorer.training.card import model_card, table_json, write_model_card
    from explorer.training.dataset import read_manifest
    from explorer.training.evaluate import evaluate_model
    from explorer.training.latency import inference_benchmark

    weights = resolve_data_path(weights)
    table = evaluate_model(
        weights,
        data,
        split=split,
        n_samples=n_samples,
        seed=seed,
        device=device,
        with_latency=False,
    )
    bench = inference_benchmark(
        weights, n_samples=n_samples, with_naive=card is not None, device=device, threads=threads
    )
    table = dataclasses.replace(
        table, latency_one_ms=bench.fast_one_ms, latency_batch8_ms=bench.fast_batch_ms
    )
    print(
        f"Table I on {data} [{split}], {table.n_samples} samples, "
        f"{table.n_unknown_cells} unknown area cells, n_s = {n_samples}, seed {seed}"
    )
    print(table.format())
    print("\n".join(bench.lines()))
    if json_out is not None:
        json_out.write_text(json.dumps(table_json(table, bench), indent=1) + "\n")
    if card is not None:
        loaded = load_weights(weights)
        text = model_card(
            weights,
            info=loaded.info,
            model_config=dataclasses.asdict(loaded.config),
            table=table,
            bench=bench,
            data_dir=data,
            dataset_config=read_manifest(data)["config"],
            split=split,
        )
        write_model_card(card, text)
        print(f"wrote {card}")
    if calibration is not None:
        from analysis.calibration import format_row, split_report
        from explorer.prediction.infer import Predictor

        predictor = Predictor.load(weights, device=device)
        rows = split_report(
            predictor,
            data,
            calibration,
            split=split,
            seed=seed,
            limit=calibration_limit,
            progress=lambda done: print(
                f"calibration: {done} samples", file=sys.stderr, flush=True
            ),
        )
        print(f"calibration on {data} [{split}]:")
        for r in rows:
            print(format_row(r))
        print(f"wrote {calibration / 'calibration.md'}")
