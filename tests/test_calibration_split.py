"""Calibration of the MC-dropout prediction on a dataset split (issue 24, item 3):
``analysis.calibration.split_calibration`` and ``explog evaluate-model --calibration DIR``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import pytest
from typer.testing import CliRunner

from tests.test_prediction_train import _dataset


@pytest.fixture(scope="module")
def split(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    from explorer.prediction.weights import save_weights
    from tests.prediction_helpers import tiny_model

    tmp = tmp_path_factory.mktemp("calibration")
    ds = _dataset(tmp)
    save_weights(tmp / "w.st", tiny_model(96))
    return Path(ds.out_dir), tmp / "w.st"


def test_split_calibration_at_ten_passes_is_table_i(split: tuple[Path, Path]) -> None:
    """The n_s = 10 samples are Table I's unknown cells with Table I's mean: the same
    accuracy, and the cell count; more passes only add variance, never cells."""
    from analysis.calibration import split_samples
    from explorer.prediction.infer import Predictor
    from explorer.training.evaluate import evaluate_model

    data, weights = split
    table = evaluate_model(weights, data, progress=False, with_latency=False)
    got = split_samples(Predictor.load(weights), data, n_samples=(1, 10))
    ten = got[10]
    assert len(ten.mean) == table.n_unknown_cells == len(got[1].mean)
    np.testing.assert_array_equal(ten.label, got[1].label)
    accuracy = float(np.mean((ten.mean > 0.5) == ten.label))
    assert accuracy == pytest.approx(table.unknown["accuracy"], abs=1e-12)
    assert np.all(got[1].variance == 0) and np.any(ten.variance > 0)
    part = split_samples(Predictor.load(weights), data, n_samples=(10,), limit=2)[10]  # 1 batch
    np.testing.assert_array_equal(part.mean, ten.mean[: len(part.mean)])


def test_evaluate_model_writes_the_calibration_report(
    split: tuple[Path, Path], tmp_path: Path
) -> None:
    from explog.cli import app

    data, weights = split
    out = tmp_path / "cal"
    args = ["evaluate-model", "--weights", str(weights), "--data", str(data)]
    result = CliRunner().invoke(app, [*args, "--calibration", str(out)])
    assert result.exit_code == 0, result.output
    for n in (1, 2, 5, 10, 20):
        assert f"n_s={n} " in result.output
    names = {p.name for p in out.iterdir()}
    assert {"calibration.md", "calibration.csv", "calibration_bins.csv"} <= names
    assert {"calibration.png", "calibration.svg", "calibration.pdf"} <= names
    text = (out / "calibration.md").read_text()
    assert "| n_s=20 |" in text and "split `test`" in text
    from analysis.calibration import load_report, replot, summary_row

    again = load_report(out)  # what replot draws from: the report's own CSVs
    assert list(again) == [f"n_s={n}" for n in (1, 2, 5, 10, 20)]
    assert again["n_s=1"].by_variance.filter(pl.col("count") > 0).height == 1  # no variance
    written = pl.read_csv(out / "calibration.csv").to_dicts()
    assert [summary_row(k, c) for k, c in again.items()] == written
    replot(out)
    (tmp_path / "file").write_text("x")
    bad = CliRunner().invoke(app, [*args, "--calibration", str(tmp_path / "file")])
    assert bad.exit_code == 2 and "is a file, not a folder" in bad.output


def test_calibration_of_logged_runs_writes_its_report(tmp_path: Path) -> None:
    """``explog calibration LOG`` from the logged means and variances alone."""
    from explog.cli import app
    from explorer.paths import PROJECT_ROOT

    log = PROJECT_ROOT / "datasets" / "reference_logs" / "two_rooms_PI_m_s0_all.mcap"
    result = CliRunner().invoke(app, ["calibration", str(log), "--out", str(tmp_path / "r")])
    assert result.exit_code == 0, result.output
    assert result.output.startswith("logged ")
    assert "| logged |" in (tmp_path / "r" / "calibration.md").read_text()
    assert (tmp_path / "r" / "calibration_bins.csv").read_text().startswith("kind,set,index")


def test_rewriting_the_model_card_keeps_its_calibration_section(tmp_path: Path) -> None:
    from explorer.training.card import write_model_card

    card = tmp_path / "card.md"
    card.write_text(
        "# c\n\n## Table I\n\nold\n\n## Calibration\n\nx\n\n### sub\n\ny\n\n"
        "## Inference latency\n\nold\n"
    )
    write_model_card(card, "# c\n\n## Table I\n\nnew\n\n## Inference latency\n\nnew\n")
    assert card.read_text() == (
        "# c\n\n## Table I\n\nnew\n\n## Calibration\n\nx\n\n### sub\n\ny\n\n"
        "## Inference latency\n\nnew\n"
    )
