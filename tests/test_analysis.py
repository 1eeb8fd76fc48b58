"""Table II from run rows: aggregation, ordering, the bold best, coverage times."""

from __future__ import annotations

import math

import numpy as np
import polars as pl

from analysis.runs import RUN_COLUMNS, time_to_coverage
from analysis.tables import exploration_table, format_markdown


def _rows() -> pl.DataFrame:
    rows = []
    for method, times in {"I_m": [100.0, 120.0], "I_n": [90.0, 96.0], "PI_m": [80.0, 82.0]}.items():
        for seed, t in enumerate(times):
            rows.append(
                {
                    "env": "envA",
                    "method": method,
                    "seed": seed,
                    "status": "finished",
                    "exploration_time_s": t,
                    "coverage": 0.99,
                    "time_to_90_s": t / 2,
                    "time_to_95_s": t * 0.8,
                    "decision_steps": 10,
                    "path_length_m": 20.0,
                    "wall_time_s": 1.0,
                    "log": "x",
                }
            )
    return pl.DataFrame(rows, schema=RUN_COLUMNS)


def test_table_orders_methods_as_the_paper_and_bolds_the_best() -> None:
    table = exploration_table(_rows())
    assert table["method"].to_list() == ["I_n", "I_m", "PI_m"]
    row = table.filter(pl.col("method") == "I_m")
    assert row["time_mean_s"][0] == 110.0
    assert math.isclose(row["time_std_s"][0], float(np.std([100, 120], ddof=1)))
    text = format_markdown(table)
    assert "| envA | 93.0 (4.2) | 110.0 (14.1) | **81.0 (1.4)** |" in text
    assert text.splitlines()[0] == "| env | I_n | I_m | PI_m |"


def test_time_to_coverage_is_the_first_crossing() -> None:
    t = np.array([0.0, 0.1, 0.2, 0.3])
    c = np.array([0.1, 0.91, 0.89, 0.96])
    assert time_to_coverage(t, c, 0.9) == 0.1
    assert time_to_coverage(t, c, 0.95) == 0.3
    assert math.isnan(time_to_coverage(t, c, 0.99))


def test_coverage_grid_holds_finished_runs_at_their_end(tmp_path) -> None:
    from analysis.figures import coverage_grid, plot_coverage

    curves = pl.DataFrame(
        {
            "sim_time_s": [0.0, 1.0, 2.0, 0.0, 1.0],
            "coverage": [0.0, 0.5, 1.0, 0.2, 0.6],
            "env": ["e"] * 5,
            "method": ["I_n"] * 5,
            "seed": [0, 0, 0, 1, 1],
        }
    )
    grid = coverage_grid(curves, step_s=1.0)
    assert grid["t_s"].to_list() == [0.0, 1.0, 2.0]
    assert np.allclose(grid["mean"].to_numpy(), [0.1, 0.55, 0.8])  # seed 1 stays at 0.6
    assert (grid["n"] == 2).all()
    out = plot_coverage(grid, tmp_path / "fig.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
