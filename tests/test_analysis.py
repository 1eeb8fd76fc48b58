"""Which runs count, Table II, and figures by suffix: aggregation a user can trust."""

from __future__ import annotations

import math

import numpy as np
import polars as pl
import pytest

from analysis.aggregate import exploration_table, select_runs
from analysis.frames import RUN_SCHEMA, time_to_coverage
from analysis.tables import DAGGER, table2, write_table
from explorer.errors import InputError


def _run(method: str, seed: int, t: float, status: str = "finished", **extra) -> dict:
    row = {
        "log": f"runs/{method}/seed{seed}.mcap",
        "log_sha256": f"sha-{method}-{seed}",
        "env": "envA",
        "method": method,
        "seed": seed,
        "status": status,
        "truncated": False,
        "problem": None,
        "score_all": False,
        "metrics": method,
        "config_hash": f"{method}-{seed}",
        "setup_hash": "setup",
        "code_version": "v1",
        "weights": "",
        "exploration_time_s": t,
        "end_time_s": t,
        "coverage": 0.99,
        "time_to_90_s": t / 2,
        "time_to_95_s": t * 0.8,
        "time_to_99_s": t * 0.9,
        "decision_steps": 10,
        "path_length_m": 20.0,
        "wall_time_s": 1.0,
        "config_json": "{}",
    }
    row.update(extra)
    return row


def _frame(rows: list[dict]) -> pl.DataFrame:
    return pl.DataFrame(rows, schema=RUN_SCHEMA)


def test_table_orders_methods_as_the_paper_with_sample_std() -> None:
    rows = [_run("I_m", 0, 100.0), _run("I_m", 1, 120.0), _run("I_n", 0, 90.0)]
    rows += [_run("I_n", 1, 96.0), _run("PI_m", 0, 80.0), _run("PI_m", 1, 82.0)]
    table = exploration_table(select_runs(_frame(rows)).counted)
    assert table["method"].to_list() == ["I_n", "I_m", "PI_m"]
    row = table.filter(pl.col("method") == "I_m")
    assert row["time_mean_s"][0] == 110.0
    assert math.isclose(row["time_std_s"][0], float(np.std([100, 120], ddof=1)))
    text = table2(table)
    assert text.markdown().splitlines()[2] == (
        "| envA | 93.0 (4.2) 2/2 | 110.0 (14.1) 2/2 | **81.0 (1.4) 2/2** |"
    )
    assert "sample std" in text.caption


def test_bad_runs_are_excluded_and_named_and_never_bold() -> None:
    rows = [
        _run("I_n", 0, 90.0),
        _run("I_n", 1, 96.0),
        # The interrupted run was the fastest: it must neither count nor be bold.
        _run("I_m", 0, 6.4, status="interrupted", coverage=0.10),
        _run("I_m", 1, 100.0),
        _run("I_m", 2, 50.0, status="truncated", truncated=True),
        _run("I_m", 3, 80.0, truncated=True),  # cut after its status record
        _run("I_m", 4, 0.0, status="corrupt", problem="not an MCAP file", env=None),
        # A copy of I_m seed 1 (same configuration and code version): one trial.
        _run("I_m", 1, 100.0, log="runs/copy/I_m_seed1.mcap"),
    ]
    selection = select_runs(_frame(rows))
    assert len(selection.counted) == 3
    reasons = dict(zip(selection.excluded["log"], selection.excluded["reason"], strict=True))
    assert reasons["runs/I_m/seed0.mcap"].startswith("interrupted at 6.4 s")
    assert reasons["runs/I_m/seed2.mcap"].startswith("truncated")
    assert reasons["runs/I_m/seed3.mcap"].startswith("truncated file")
    assert reasons["runs/I_m/seed4.mcap"] == "unreadable: not an MCAP file"
    # The first by path counts; the copy is listed as its duplicate.
    assert reasons["runs/copy/I_m_seed1.mcap"].startswith("duplicate of runs/I_m/seed1.mcap")
    assert len(selection.warnings) == 1 and "counted once" in selection.warnings[0]
    table = exploration_table(selection.counted)
    i_m = table.filter(pl.col("method") == "I_m").row(0, named=True)
    assert i_m["n"] == 1 and i_m["time_mean_s"] == 100.0
    assert table.filter(pl.col("best"))["method"].to_list() == ["I_n"]


def test_capped_and_stalled_runs_count_at_their_end_and_are_marked() -> None:
    rows = [_run("I_n", 0, 90.0), _run("I_n", 1, 96.0)]
    rows += [_run("I_v", 0, 30.0, status="stalled", coverage=0.5), _run("I_v", 1, 40.0)]
    rows += [_run("I_m", 0, 1200.0, status="capped"), _run("I_m", 1, 100.0)]
    table = exploration_table(select_runs(_frame(rows)).counted)
    i_m = table.filter(pl.col("method") == "I_m").row(0, named=True)
    assert (i_m["n"], i_m["finished"], i_m["capped"]) == (2, 1, 1)
    assert i_m["time_mean_s"] == 650.0  # the capped trial is not dropped
    cells = table2(table).rows[0]
    assert cells[1:] == ["93.0 (4.2) 2/2", f"35.0 (7.1) 1/2{DAGGER}", f"650.0 (777.8) 1/2{DAGGER}"]
    # The stalled method has the lowest mean but did not finish: I_n is the best.
    assert table.filter(pl.col("best"))["method"].to_list() == ["I_n"]


def test_mixed_code_versions_or_weights_need_allow_mixed() -> None:
    rows = [_run("I_n", 0, 90.0), _run("I_n", 1, 96.0, code_version="v2")]
    with pytest.raises(InputError, match="code versions v1, v2.*--allow-mixed"):
        select_runs(_frame(rows))
    assert len(select_runs(_frame(rows), allow_mixed=True).counted) == 2
    rows = [_run("PI_m", 0, 90.0, weights="aa"), _run("PI_m", 1, 96.0, weights="bb")]
    rows.append(_run("I_n", 0, 90.0))  # no weights: not a third kind
    with pytest.raises(InputError, match="weights aa, bb"):
        select_runs(_frame(rows))
    rows = [_run("I_n", 0, 90.0), _run("I_m", 0, 96.0, setup_hash="other")]
    with pytest.raises(InputError, match="setups"):
        select_runs(_frame(rows))


def test_tables_are_written_as_markdown_latex_and_csv(tmp_path) -> None:
    rows = [_run("I_n", 0, 90.0), _run("I_n", 1, 96.0), _run("PI_var1", 0, 80.0)]
    table = exploration_table(select_runs(_frame(rows)).counted)
    paths = write_table(table2(table), table, tmp_path / "table2")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table2.csv", "table2.md", "table2.tex"]
    tex = (tmp_path / "table2.tex").read_text()
    assert "$PI_{var1}$" in tex and "\\textbf{80.0 (-) 1/1}" in tex
    csv = pl.read_csv(paths[2])
    assert csv["time_mean_s"].to_list() == [93.0, 80.0]


def test_time_to_coverage_is_the_first_crossing() -> None:
    t = np.array([0.0, 0.1, 0.2, 0.3])
    c = np.array([0.1, 0.91, 0.89, 0.96])
    assert time_to_coverage(t, c, 0.9) == 0.1
    assert time_to_coverage(t, c, 0.95) == 0.3
    assert math.isnan(time_to_coverage(t, c, 0.99))


def test_coverage_grid_holds_ended_runs_and_uses_the_sample_std(tmp_path) -> None:
    from analysis.figures import coverage_grid, plot_coverage, save_figure

    curves = pl.DataFrame(
        {
            "log": ["a", "a", "a", "b", "b"],
            "sim_time_s": [0.0, 1.0, 2.0, 0.0, 1.0],
            "coverage": [0.0, 0.5, 1.0, 0.2, 0.6],
            "env": ["e"] * 5,
            "method": ["PI_m"] * 5,
            "seed": [0, 0, 0, 1, 1],
        }
    )
    grid = coverage_grid(curves, step_s=1.0)
    assert grid["t_s"].to_list() == [0.0, 1.0, 2.0]
    assert np.allclose(grid["mean"].to_numpy(), [0.1, 0.55, 0.8])  # b stays at 0.6
    assert np.allclose(grid["std"].to_numpy(), np.std([[0, 0.5, 1], [0.2, 0.6, 0.6]], 0, ddof=1))
    fig = plot_coverage(grid)
    magic = {".png": b"\x89PNG\r\n\x1a\n", ".svg": b"<?xml", ".pdf": b"%PDF"}
    for suffix, head in magic.items():
        out = save_figure(fig, tmp_path / f"fig{suffix}")
        assert out.read_bytes().startswith(head), suffix
    before = (tmp_path / "fig.png").read_bytes()
    with pytest.raises(InputError, match="--overwrite"):
        save_figure(fig, tmp_path / "fig.png")
    assert (tmp_path / "fig.png").read_bytes() == before
    with pytest.raises(InputError, match="suffix"):
        save_figure(fig, tmp_path / "fig.jpg")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fig.pdf", "fig.png", "fig.svg"]
